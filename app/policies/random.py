"""The random baseline: a random cloth pixel, a random direction, mWORD's stretch distance; a push
the robot cannot execute is drawn again (up to `MAX_DRAWS` times)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from ..actions import ActionError, PixelAction
from .base import Observation, PolicyContext
from .fallback import MAX_DRAWS, first_executable, push_along, stretch_distance_px


class RandomPolicy:
    name = "random"
    stochastic = True

    def __init__(self, context: PolicyContext) -> None:
        self.context = context
        # one stream for the whole trial; each replicate of a seed its own
        entropy = context.seed if context.replicate is None else [context.seed, context.replicate]
        self.rng = np.random.default_rng(entropy)

    def draw(self, observation: Observation, cloth: tuple[np.ndarray, ...]) -> PixelAction | None:
        """One push from a random cloth pixel (None: this draw gives no direction)."""
        rows, cols = cloth
        index = int(self.rng.integers(len(rows)))
        angle = float(self.rng.uniform(0, 2 * np.pi))
        start = (float(cols[index]), float(rows[index]))
        return push_along(
            start,
            (np.cos(angle), np.sin(angle)),
            stretch_distance_px(observation),
            self.name,
            observation.frame,
        )

    def _draws(self, observation: Observation) -> Iterator[PixelAction]:
        assert observation.result is not None  # checked by decide
        cloth = np.nonzero(observation.result.mask)
        for _ in range(MAX_DRAWS):
            action = self.draw(observation, cloth)
            if action is not None:
                yield action

    def decide(self, observation: Observation) -> PixelAction:
        if observation.result is None:
            raise ActionError(f"no cloth to push: {observation.problem}")
        return first_executable(self._draws(observation), observation.frame, self.context, MAX_DRAWS)


POLICY = RandomPolicy
