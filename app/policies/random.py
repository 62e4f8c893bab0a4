"""The random baseline: a random cloth pixel, a random direction, the shared fixed distance."""

from __future__ import annotations

import numpy as np

from perception import MwordConfig, MwordResult

from ..actions import PixelAction


class RandomPolicy:
    name = "random"

    def __init__(self, config: MwordConfig, seed: int = 0) -> None:
        self.distance_px = config.stretch.fixed_px
        self.rng = np.random.default_rng(seed)

    def decide(self, image: np.ndarray, result: MwordResult) -> PixelAction:
        rows, cols = np.nonzero(result.mask)
        index = int(self.rng.integers(len(rows)))
        start = (float(cols[index]), float(rows[index]))
        angle = float(self.rng.uniform(0, 2 * np.pi))
        end = (start[0] + np.cos(angle) * self.distance_px, start[1] + np.sin(angle) * self.distance_px)
        return PixelAction(start, end, self.name)


POLICY = RandomPolicy
