"""Ablation `mword-radial`: mWORD's operation point, pushed straight away from the cloth's centre
of mass — the Gabor direction dropped, to measure whether the direction matters."""

from __future__ import annotations

from perception import MwordResult
from perception.mword import Proposal

from .fallback import outward
from .mword import MwordPolicy


class MwordRadialPolicy(MwordPolicy):
    name = "mword-radial"

    def direction(self, proposal: Proposal, result: MwordResult) -> tuple[float, float] | None:
        return outward(proposal.operation_point, result.com)


POLICY = MwordRadialPolicy
