"""mWORD's own proposal: the operation point and outward stretch of the most wrinkled block — or,
when the robot cannot execute that push, of the next block by magnitude that it can."""

from __future__ import annotations

from collections.abc import Iterator

from perception import MwordResult
from perception.mword import Proposal, ranked_proposals

from ..actions import ActionError, PixelAction
from .base import Observation, PolicyContext
from .fallback import first_executable, push_along, stretch_distance_px


class MwordPolicy:
    """Subclasses (the ablations) change which analysis ranks the blocks (`ranked`) or the
    direction of the push (`direction`); distance, mapping and checks stay mWORD's."""

    name = "mword"
    stochastic = False

    def __init__(self, context: PolicyContext) -> None:
        self.context = context

    def ranked(self, observation: Observation) -> MwordResult:
        assert observation.result is not None  # checked by decide
        return observation.result

    def direction(self, proposal: Proposal, result: MwordResult) -> tuple[float, float] | None:
        return proposal.stretch_direction

    def _candidates(self, observation: Observation, result: MwordResult) -> Iterator[PixelAction]:
        distance = stretch_distance_px(observation)
        for proposal in ranked_proposals(result, self.context.mword):
            direction = self.direction(proposal, result)
            if direction is not None:
                yield push_along(proposal.operation_point, direction, distance, self.name, observation.frame)

    def decide(self, observation: Observation) -> PixelAction:
        if observation.result is None:
            raise ActionError(f"no cloth to push: {observation.problem}")
        result = self.ranked(observation)
        if result.operation_point is None:
            raise ActionError("mWORD found no wrinkle to remove (every block has zero magnitude)")
        return first_executable(self._candidates(observation, result), observation.frame, self.context)


POLICY = MwordPolicy
