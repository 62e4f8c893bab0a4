"""The two hardware seams: one `Camera` and one `Robot` protocol, one file per backend.

The trial engine sees only these. A backend raises `DeviceUnavailable` when its hardware is not
there (with one line saying what and how to fix it), `TargetRefused` before anything moves when a
target fails the workspace or reachability check, and `RobotFault` when motion failed.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from perception.errors import MwordError

from .geometry import CameraIntrinsics


class DeviceUnavailable(MwordError, RuntimeError):
    """The camera or robot is not connected (or its driver is missing)."""


class TargetRefused(MwordError, ValueError):
    """A motion target outside the workspace or out of the arm's reach; nothing was sent."""


class RobotFault(MwordError, RuntimeError):
    """Motion started but failed (control-loop error, reflex, e-stop)."""


@dataclass
class Frame:
    """One colour image with what is needed to map its pixels onto the table.

    `depth_m` is optional: a metric depth image (H, W) float32, z along the optical axis in metres,
    aligned pixel for pixel with `image`, 0 where unknown — from cameras that have one (the sim's
    depth render, a D435's depth aligned to colour), for the wrinkle height (`perception.height`);
    a folder of images has none."""

    image: np.ndarray  # (H, W, 3) uint8 BGR
    intrinsics: CameraIntrinsics
    base_T_cam: np.ndarray  # 4×4, OpenCV camera frame in the robot base frame
    timestamp: float
    index: int = 0
    depth_m: np.ndarray | None = None


@runtime_checkable
class Camera(Protocol):
    @property
    def intrinsics(self) -> CameraIntrinsics: ...

    def read(self) -> Frame:
        """The latest frame (blocking until one exists)."""
        ...

    def close(self) -> None: ...


@runtime_checkable
class ColourOnRequest(Protocol):
    """A camera whose depth costs a separate render (the simulated one): `read_colour` skips it,
    for frames only shown, never measured (robot.live)."""

    def read_colour(self) -> Frame: ...


@dataclass(frozen=True)
class Push:
    """One press–drag–lift in the robot base frame — the only shape a push has, from the policy's
    pixels (`app.actions.to_world`) to `Robot.push`.

    `point` is the finger-ball centre resting on the cloth where the press starts, `direction` the
    horizontal unit direction of the drag, `distance` the metres dragged, `requested_distance` what
    the pixels asked for (more than `distance` when the safety checks shortened the push).
    Construction normalises the direction and refuses what no robot could do, before anything moves.
    """

    point: tuple[float, float, float]
    direction: tuple[float, float]
    distance: float
    requested_distance: float

    def __post_init__(self) -> None:
        point = np.asarray(self.point, float).ravel()
        direction = np.asarray(self.direction, float).ravel()
        if point.shape != (3,) or not np.all(np.isfinite(point)):
            raise TargetRefused(f"the push point must be three finite metres (x, y, z), got {self.point}")
        if direction.shape != (2,) or not np.all(np.isfinite(direction)) or np.linalg.norm(direction) < 1e-9:
            raise TargetRefused("the push direction is zero: give a direction with a horizontal component")
        for name in ("distance", "requested_distance"):
            value = getattr(self, name)
            if not isinstance(value, (int, float, np.floating)) or not np.isfinite(value) or value <= 0:
                raise TargetRefused(
                    f"the push {name.replace('_', ' ')} must be a positive number of metres, got {value}"
                )
        if self.distance > self.requested_distance + 1e-12:
            raise TargetRefused(
                f"a push cannot be longer ({self.distance} m) than requested ({self.requested_distance} m)"
            )
        direction = direction / np.linalg.norm(direction)
        object.__setattr__(self, "point", tuple(float(v) for v in point))
        object.__setattr__(self, "direction", (float(direction[0]), float(direction[1])))
        object.__setattr__(self, "distance", float(self.distance))
        object.__setattr__(self, "requested_distance", float(self.requested_distance))

    @classmethod
    def of(
        cls, point: Sequence[float] | np.ndarray, direction: Sequence[float] | np.ndarray, distance: float
    ) -> Push:
        """A push as requested (not shortened)."""
        return cls(tuple(point), tuple(direction), distance, distance)

    @property
    def end(self) -> tuple[float, float, float]:
        """Where the drag ends (finger centre, same height as `point`)."""
        x, y, z = self.point
        return (x + self.direction[0] * self.distance, y + self.direction[1] * self.distance, z)

    def waypoints(self, lift: float) -> np.ndarray:
        """Finger-centre waypoints (4, 3): above the start, on it, on the end, above the end."""
        up = np.array([0.0, 0.0, lift])
        start, end = np.array(self.point), np.array(self.end)
        return np.array([start + up, start, end, end + up])

    def shortened(self, distance: float) -> Push:
        """The same push dragged only `distance` metres; the requested distance is kept."""
        return dataclasses.replace(self, distance=distance)


@dataclass(frozen=True)
class PushReport:
    """What the robot actually did for one press–drag–lift.

    `start` is the planned contact start; `end` is where the finger centre actually was when the
    drag ended — at the end of the contact, or where the e-stop caught it (`stopped`).
    """

    start: tuple[float, float, float]
    end: tuple[float, float, float]
    stopped: bool = False
    duration_s: float = 0.0
    sim_time_s: float | None = None
    message: str = ""


@runtime_checkable
class Robot(Protocol):
    def home(self) -> None:
        """Go to the observation pose (camera over the cloth, finger out of view)."""
        ...

    def check_push(self, push: Push) -> None:
        """Raise TargetRefused if this push is not allowed (nothing moves)."""
        ...

    def push(self, push: Push) -> PushReport:
        """Move above the push's point, press, drag, lift and return to the observation pose.
        An e-stop during it ends the motion and is reported (`PushReport.stopped`), not raised."""
        ...

    def stop(self) -> None:
        """E-stop: stop motion now; later pushes are refused until `reset_stop`."""
        ...

    def estopped(self) -> bool:
        """True from `stop` until `reset_stop`: no push and no trial start meanwhile."""
        ...

    def reset_stop(self) -> None: ...

    def state(self) -> str:
        """One line for the operator: idle, moving, stopped, fault: …"""
        ...

    def close(self) -> None: ...
