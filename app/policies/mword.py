"""mWORD's own proposal: the operation point and outward stretch of the most wrinkled block."""

from __future__ import annotations

import numpy as np

from perception import MwordConfig, MwordResult

from ..actions import ActionError, PixelAction


class MwordPolicy:
    name = "mword"

    def __init__(self, config: MwordConfig, seed: int = 0) -> None:
        self.config = config

    def decide(self, image: np.ndarray, result: MwordResult) -> PixelAction:
        if result.operation_point is None or result.stretch_end is None:
            raise ActionError("mWORD found no wrinkle to remove (every block has zero magnitude)")
        return PixelAction(result.operation_point, result.stretch_end, self.name)


POLICY = MwordPolicy
