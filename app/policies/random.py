"""The random baseline: a random cloth pixel, a random direction, the shared fixed distance."""

from __future__ import annotations

import numpy as np

from ..actions import ActionError, PixelAction
from .base import Observation, PolicyContext


class RandomPolicy:
    name = "random"

    def __init__(self, context: PolicyContext) -> None:
        self.distance_px = context.mword.stretch.fixed_px
        self.rng = np.random.default_rng(context.seed)  # one stream for the whole trial

    def decide(self, observation: Observation) -> PixelAction:
        if observation.result is None:
            raise ActionError(f"no cloth to push: {observation.problem}")
        rows, cols = np.nonzero(observation.result.mask)
        index = int(self.rng.integers(len(rows)))
        start = (float(cols[index]), float(rows[index]))
        angle = float(self.rng.uniform(0, 2 * np.pi))
        end = (start[0] + np.cos(angle) * self.distance_px, start[1] + np.sin(angle) * self.distance_px)
        return PixelAction(start, end, self.name, observation.frame.index)


POLICY = RandomPolicy
