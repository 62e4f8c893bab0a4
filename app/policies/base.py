"""The `Policy` protocol: an observation in, a pixel action out.

A new policy (the thesis's future learned one, say) is one module in `app/policies/` that defines
a class with a `name` and `decide`, and a module-level `POLICY = ThatClass`; it is built once per
trial from a `PolicyContext` (so a random policy keeps one generator, seeded by the trial's seed,
for the whole trial). It then shows up in `mword trial --policy`, `mword bench --policies` and the
console's actor list. Policies see what a camera sees; the context's rig is the one seam through
which a policy may see more — the simulated world, for the mesh oracle — and such a policy refuses
(ConfigError) a rig that has no world, instead of the engine special-casing it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from perception import MwordConfig, MwordResult
from perception.height import HeightMeasure
from robot.protocols import Frame, Push
from robot.rig import Rig

from ..actions import MIN_PUSH_FRACTION, PixelAction, executable_push


@dataclass
class Observation:
    """One camera frame and mWORD's analysis of it (None with the reason when there is no cloth)."""

    frame: Frame
    result: MwordResult | None
    coverage: float
    problem: str | None = None
    height: HeightMeasure | None = None  # the wrinkle height, where the camera gives depth


@dataclass(frozen=True)
class PolicyContext:
    """What a policy is built from: the trial's mWORD settings, its seed, the rig, and the trial's
    shortening rule, so a policy that checks its proposals checks them exactly as the engine will
    execute them (docs/ARCHITECTURE.md, "Policies")."""

    mword: MwordConfig
    seed: int
    rig: Rig
    min_push_fraction: float = MIN_PUSH_FRACTION
    replicate: int | None = None  # a stochastic policy's run on the seed (`mword bench --repeats`)

    def executable(self, action: PixelAction, frame: Frame) -> Push:
        """The push the engine would run for `action` on `frame` (`app.actions.executable_push` with
        this rig's table and robot check and the trial's shortening). Raises ActionError or
        robot.protocols.TargetRefused when the engine would refuse it."""
        return executable_push(
            action, frame, self.rig.table, self.rig.robot.check_push, self.min_push_fraction
        )


@runtime_checkable
class Policy(Protocol):
    name: str

    def decide(self, observation: Observation) -> PixelAction:
        """Choose the next push; raise `app.actions.ActionError` when there is nothing sensible to do."""
        ...


class PolicyFactory(Protocol):
    name: str
    stochastic: bool  # draws at random: `mword bench --repeats K` runs it K times per seed

    def __call__(self, context: PolicyContext) -> Policy: ...
