"""Ablation `mword-literal`: the thesis's Algorithm 2 as written (`MwordConfig.mode =
"thesis-literal"`: per-block kernel sums, m = max_i L(i), no eroded mask or background fill) picks
the block, so the project's changes to mWORD can be measured against the thesis. The push is
mWORD's otherwise: its distance on the frame, its operation-point rule, the same checks."""

from __future__ import annotations

import dataclasses

from perception import MwordResult, analyze

from .base import Observation, PolicyContext
from .mword import MwordPolicy


class MwordLiteralPolicy(MwordPolicy):
    name = "mword-literal"

    def __init__(self, context: PolicyContext) -> None:
        super().__init__(
            dataclasses.replace(context, mword=dataclasses.replace(context.mword, mode="thesis-literal"))
        )

    def ranked(self, observation: Observation) -> MwordResult:
        return analyze(observation.frame.image, self.context.mword)


POLICY = MwordLiteralPolicy
