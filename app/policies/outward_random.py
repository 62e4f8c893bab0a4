"""Baseline `outward-random`: a random cloth pixel pushed straight away from the cloth's centre of
mass — mWORD's outward flip without any wrinkle detection, the strongest image-only baseline
measured so far. Seeded, distance, checks and redraws as `random`."""

from __future__ import annotations

import numpy as np

from ..actions import PixelAction
from .base import Observation
from .fallback import outward, push_along, stretch_distance_px
from .random import RandomPolicy


class OutwardRandomPolicy(RandomPolicy):
    name = "outward-random"

    def draw(self, observation: Observation, cloth: tuple[np.ndarray, ...]) -> PixelAction | None:
        assert observation.result is not None
        rows, cols = cloth
        index = int(self.rng.integers(len(rows)))
        start = (float(cols[index]), float(rows[index]))
        direction = outward(start, observation.result.com)
        if direction is None:
            return None
        return push_along(start, direction, stretch_distance_px(observation), self.name, observation.frame)


POLICY = OutwardRandomPolicy
