"""What the image policies share: mWORD's stretch distance, an outward push, and trying
alternatives until one is a push the robot can execute.

A proposal the safety checks refuse is not the end for a policy with alternatives (a stochastic
policy draws again, mWORD takes the next block by magnitude), so the check is made here, inside
the policy, with the engine's own `executable_push` on the rig's table and robot and the trial's
shortening (`PolicyContext.executable`) — as the oracle does — and the engine executes what it is
handed unchanged. The returned action says how many proposals were checked (`PixelAction.tries`,
recorded in the step's `action.tries`), so a session shows how often the first was refused.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable

import numpy as np

from robot.protocols import Frame, TargetRefused

from ..actions import ActionError, PixelAction
from .base import Observation, PolicyContext

# How many draws a stochastic policy makes before it gives up and the trial ends as refused.
MAX_DRAWS = 20


class NothingExecutable(ActionError, TargetRefused):
    """Every proposal a policy had was refused by the safety checks: the trial ends as refused.
    Both an ActionError (no proposal, as the console reports it) and a TargetRefused (the robot's
    checks said no, as the engine stops on it)."""


def stretch_distance_px(observation: Observation) -> float:
    """mWORD's stretch distance on this frame: every image policy pushes this far, so the arms of a
    comparison differ only in where and in which direction they push."""
    if observation.result is None:
        raise ActionError(f"no cloth to push: {observation.problem}")
    return observation.result.stretch_distance_px


def push_along(
    start: tuple[float, float], direction: tuple[float, float], distance_px: float, source: str, frame: Frame
) -> PixelAction:
    """Press at `start` and drag `distance_px` along the unit `direction`, on `frame`'s pixels."""
    end = (start[0] + direction[0] * distance_px, start[1] + direction[1] * distance_px)
    return PixelAction(
        (float(start[0]), float(start[1])), (float(end[0]), float(end[1])), source, frame.index
    )


def outward(point: tuple[float, float], com: tuple[float, float]) -> tuple[float, float] | None:
    """Unit vector from the centre of mass to `point` (None when they coincide within a pixel)."""
    delta = np.subtract(point, com)
    length = float(np.hypot(delta[0], delta[1]))
    if length < 1.0:
        return None
    return float(delta[0] / length), float(delta[1] / length)


def first_executable(
    candidates: Iterable[PixelAction], frame: Frame, context: PolicyContext, limit: int | None = None
) -> PixelAction:
    """The first of `candidates` (at most `limit`) the engine would execute on `frame`
    (`PolicyContext.executable`: a push beyond the reach is shortened, as the engine shortens it).
    Raises NothingExecutable when every one checked was refused, ActionError when there was none
    to check."""
    tries, reason = 0, ""
    for action in candidates:
        if limit is not None and tries >= limit:
            break
        tries += 1
        try:
            context.executable(action, frame)
        except (ActionError, TargetRefused) as error:
            reason = str(error)
            continue
        return dataclasses.replace(action, tries=tries)
    if tries == 0:
        raise ActionError("there is no push to propose on this frame")
    raise NothingExecutable(f"none of {tries} proposed pushes can be executed; the last: {reason}")
