"""What the robot may do, in image terms: where on the image a push may start and end (the
`PushGuard`'s workspace box and the Panda's reach, projected through the camera), and why a
refused plan was refused, said in the operator's words rather than in robot-frame metres.

Both ask the robot's own `check_push` (the one guard every backend runs before it moves), so
what is drawn is what Execute would allow, on any rig.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from robot.geometry import TableGeometry, pixels_to_plane
from robot.protocols import Frame, Push, TargetRefused

from .actions import ActionError, PixelAction, executable_push, to_world

GRID_PX = 12  # the reach map's sampling step on the image; the outline is drawn from it
PROBE_M = 0.005  # a push this short probes whether the finger may press at a point at all

OUT_OF_REACH_START = (
    "the start of this push is outside the arm's reach (dashed outline) — click the point inside it"
)
OUT_OF_REACH_END = "the end of this push is out of the arm's reach — shorten it or start nearer the middle"

Check = Callable[[Push], object]


def reachable_at(check: Check, point: np.ndarray, table: TableGeometry) -> bool:
    """Whether the finger may press at a table point (a tiny push there passes the guard)."""
    try:
        check(Push.of((float(point[0]), float(point[1]), table.finger_center_z), (1.0, 0.0), PROBE_M))
    except TargetRefused:
        return False
    return True


def reach_mask(frame: Frame, table: TableGeometry, check: Check, step: int = GRID_PX) -> np.ndarray:
    """(H, W) bool: the image pixels whose point on the cloth top the finger may press at,
    sampled every `step` pixels and scaled up (the outline is as fine as the grid)."""
    intrinsics = frame.intrinsics
    us = np.arange(step / 2, intrinsics.width, step)
    vs = np.arange(step / 2, intrinsics.height, step)
    grid = np.array([(u, v) for v in vs for u in us], float)
    points = pixels_to_plane(intrinsics, frame.base_T_cam, grid, table.cloth_top_z)
    allowed = np.array(
        [np.all(np.isfinite(p)) and reachable_at(check, p, table) for p in points], np.uint8
    ).reshape(len(vs), len(us))
    return cv2.resize(allowed, (intrinsics.width, intrinsics.height), interpolation=cv2.INTER_NEAREST) > 0


def reach_outline(mask: np.ndarray) -> tuple[np.ndarray, ...]:
    """The allowed region's boundary as image polygons (what the picture draws)."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    return tuple(contours)


@dataclass(frozen=True, eq=False)
class ReachMap:
    """Where the finger may not press (dimmed on the image) and the boundary (outlined)."""

    outside: np.ndarray
    outline: tuple[np.ndarray, ...]


def reach_map(frame: Frame, table: TableGeometry, check: Check) -> ReachMap:
    mask = reach_mask(frame, table, check)
    return ReachMap(~mask, reach_outline(mask))


@dataclass(frozen=True)
class PlanCheck:
    """A plan as the robot would take it: `allowed` False with `reason` in image terms, or True
    with `end` where the (possibly shortened) push really ends on the image."""

    allowed: bool
    reason: str | None = None
    end: tuple[float, float] | None = None
    label: str | None = None  # a few words drawn beside the plan on the image

    @property
    def shortened(self) -> bool:
        return self.allowed and self.label is not None


def check_plan(
    action: PixelAction, frame: Frame, table: TableGeometry, check: Check, min_fraction: float
) -> PlanCheck:
    """What Execute would do with `action` (the engine's own `executable_push`), before it is sent."""
    try:
        push = executable_push(action, frame, table, check, min_fraction)
    except ActionError as error:
        return PlanCheck(False, str(error), label="cannot run")
    except TargetRefused:
        start = to_world(action, frame, table).point
        if reachable_at(check, np.asarray(start), table):
            return PlanCheck(False, OUT_OF_REACH_END, label="end out of reach")
        return PlanCheck(False, OUT_OF_REACH_START, label="start out of reach")
    if push.distance >= push.requested_distance:
        return PlanCheck(True, end=action.end)
    fraction = push.distance / push.requested_distance
    end = np.add(action.start, np.subtract(action.end, action.start) * fraction)
    return PlanCheck(
        True, end=(float(end[0]), float(end[1])), label=f"shortened to {fraction:.0%} to stay in reach"
    )
