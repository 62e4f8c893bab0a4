"""mWORD's own proposal: the operation point and outward stretch of the most wrinkled block."""

from __future__ import annotations

from ..actions import ActionError, PixelAction
from .base import Observation, PolicyContext


class MwordPolicy:
    name = "mword"

    def __init__(self, context: PolicyContext) -> None:
        pass

    def decide(self, observation: Observation) -> PixelAction:
        result = observation.result
        if result is None or result.operation_point is None or result.stretch_end is None:
            raise ActionError("mWORD found no wrinkle to remove (every block has zero magnitude)")
        return PixelAction(result.operation_point, result.stretch_end, self.name, observation.frame.index)


POLICY = MwordPolicy
