"""Actions in pixels (what a policy or a human decides) and in metres (the `robot.protocols.Push`
the robot gets).

Both the human's two clicks and mWORD's proposal become the same `PixelAction`, and one function
maps it through the camera geometry onto the table, so the two arms of a comparison differ only in
who chose the pixels.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from perception.errors import MwordError
from robot.geometry import TableGeometry, pixels_to_plane, project_points
from robot.protocols import Frame, Push
from robot.workspace import longest_allowed_push

# A push the workspace or reach check refuses is shortened to the longest allowed one, down to
# this fraction of the stretch distance (1.0: never shorten).
MIN_PUSH_FRACTION = 0.5


class ActionError(MwordError, ValueError):
    """An action that cannot be executed as given (off the image, zero length, ...)."""


@dataclass(frozen=True)
class PixelAction:
    """Press at `start` and drag to `end`, both (u, v) pixels; `source` names who decided,
    `frame_index` the camera frame it was planned on (the engine refuses it once the frame changed)
    and `tries` how many proposals the policy drew before this one passed the safety checks."""

    start: tuple[float, float]
    end: tuple[float, float]
    source: str
    frame_index: int | None = None
    tries: int = 1

    @classmethod
    def from_clicks(
        cls,
        first: tuple[float, float],
        second: tuple[float, float],
        distance_px: float,
        source: str = "human",
        frame_index: int | None = None,
    ) -> PixelAction:
        """The thesis's baseline: first click = operation point, direction first → second,
        the fixed stretch distance shared with mWORD."""
        delta = np.subtract(second, first)
        length = float(np.linalg.norm(delta))
        if length < 3.0:
            raise ActionError(
                "the two clicks are at the same place: click the point, then a direction away from it"
            )
        end = np.add(first, delta / length * distance_px)
        return cls((float(first[0]), float(first[1])), (float(end[0]), float(end[1])), source, frame_index)

    @property
    def length_px(self) -> float:
        return float(np.hypot(self.end[0] - self.start[0], self.end[1] - self.start[1]))


def check_on_image(action: PixelAction, width: int, height: int) -> None:
    u, v = action.start
    if not (0 <= u < width and 0 <= v < height):
        raise ActionError(f"the operation point ({u:.0f}, {v:.0f}) is off the {width}×{height} image")


def to_world(action: PixelAction, frame: Frame, table: TableGeometry) -> Push:
    """Both pixels onto the cloth-top plane; the finger centre sits one ball radius above."""
    check_on_image(action, frame.intrinsics.width, frame.intrinsics.height)
    if action.length_px < 1.0:
        raise ActionError("the push has zero length: give a direction")
    start, end = pixels_to_plane(
        frame.intrinsics, frame.base_T_cam, np.array([action.start, action.end]), table.cloth_top_z
    )
    delta = (end - start)[:2]
    distance = float(np.linalg.norm(delta))
    if not np.isfinite(distance) or distance < 1e-6:
        raise ActionError("the two pixels land on the same point of the table: give a direction")
    return Push.of((float(start[0]), float(start[1]), table.finger_center_z), delta / distance, distance)


def stretch_pixels(distance_m: float, frame: Frame, table: TableGeometry) -> float:
    """How many pixels `distance_m` on the cloth spans in `frame` at the image centre (the mean of
    its extent along the table's x and y), so a stretch stated in metres asks every rig for the
    same physical push."""
    intrinsics = frame.intrinsics
    centre = np.array([[(intrinsics.width - 1) / 2, (intrinsics.height - 1) / 2]])
    (point,) = pixels_to_plane(intrinsics, frame.base_T_cam, centre, table.cloth_top_z)
    ends = np.array([point, point + [distance_m, 0.0, 0.0], point + [0.0, distance_m, 0.0]])
    origin, along_x, along_y = project_points(intrinsics, frame.base_T_cam, ends)
    spans = (float(np.linalg.norm(along_x - origin)), float(np.linalg.norm(along_y - origin)))
    if not all(np.isfinite(spans)) or min(spans) < 1.0:
        raise ActionError(
            f"a {distance_m * 100:.1f} cm stretch spans under a pixel in this camera: check the calibration"
        )
    return (spans[0] + spans[1]) / 2


def executable_push(
    action: PixelAction,
    frame: Frame,
    table: TableGeometry,
    check: Callable[[Push], object],
    min_fraction: float = MIN_PUSH_FRACTION,
) -> Push:
    """The push the robot runs for `action`: mapped onto the cloth top (`to_world`), then shortened
    to the longest one `check` allows (`longest_allowed_push`). The engine executes exactly this,
    and the oracle plans with it, so a planned push is the push sent. Raises ActionError or
    robot.protocols.TargetRefused."""
    return longest_allowed_push(check, to_world(action, frame, table), min_fraction)
