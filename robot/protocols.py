"""The two hardware seams: one `Camera` and one `Robot` protocol, one file per backend.

The trial engine sees only these. A backend raises `DeviceUnavailable` when its hardware is not
there (with one line saying what and how to fix it), `TargetRefused` before anything moves when a
target fails the workspace or reachability check, and `RobotFault` when motion failed.
"""

from __future__ import annotations

from perception.errors import MwordError
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from .geometry import CameraIntrinsics


class DeviceUnavailable(MwordError, RuntimeError):
    """The camera or robot is not connected (or its driver is missing)."""


class TargetRefused(MwordError, ValueError):
    """A motion target outside the workspace or out of the arm's reach; nothing was sent."""


class RobotFault(MwordError, RuntimeError):
    """Motion started but failed (control-loop error, reflex, e-stop)."""


@dataclass
class Frame:
    """One colour image with what is needed to map its pixels onto the table."""

    image: np.ndarray  # (H, W, 3) uint8 BGR
    intrinsics: CameraIntrinsics
    base_T_cam: np.ndarray  # 4×4, OpenCV camera frame in the robot base frame
    timestamp: float
    index: int = 0
    depth: np.ndarray | None = None  # (H, W) metres aligned to the colour image, where the camera has it


@runtime_checkable
class Camera(Protocol):
    @property
    def intrinsics(self) -> CameraIntrinsics: ...

    def read(self) -> Frame:
        """The latest frame (blocking until one exists)."""
        ...

    def close(self) -> None: ...


@dataclass
class PushReport:
    """What the robot actually did for one press–drag–lift."""

    start: tuple[float, float, float]
    end: tuple[float, float, float]
    finger_path: list[tuple[float, float, float]] = field(default_factory=list)
    duration_s: float = 0.0
    sim_time_s: float | None = None
    message: str = ""
    stopped: bool = False  # the e-stop interrupted the push; `end` is where the finger was then


@runtime_checkable
class Robot(Protocol):
    def home(self) -> None:
        """Go to the observation pose (camera over the cloth, finger out of view)."""
        ...

    def check_push(self, point: np.ndarray, direction: np.ndarray, distance: float) -> None:
        """Raise TargetRefused if this push is not allowed; `point` is on the cloth (base frame, m)."""
        ...

    def push(self, point: np.ndarray, direction: np.ndarray, distance: float) -> PushReport:
        """Move above `point`, press, drag `distance` metres along the horizontal `direction`,
        lift and return to the observation pose."""
        ...

    def stop(self) -> None:
        """E-stop: stop motion now; later pushes are refused until `reset_stop`."""
        ...

    def reset_stop(self) -> None: ...

    def estopped(self) -> bool:
        """True while the e-stop is engaged: no push and no trial start until `reset_stop`."""
        ...

    def state(self) -> str:
        """One line for the operator: idle, moving, stopped, fault: …"""
        ...

    def close(self) -> None: ...
