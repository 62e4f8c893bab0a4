"""Recorded camera data without a robot: a folder of images or a RealSense recording, analysed and
shown, with an `OfflineRobot` that refuses every push — offline analysis of real data."""

from __future__ import annotations

from pathlib import Path

from .folder_camera import FolderCamera
from .geometry import TableGeometry
from .protocols import Camera, DeviceUnavailable, PushReport, TargetRefused
from .realsense import RECORDING_SUFFIXES, RealSenseCamera
from .rig import Rig

OFFLINE = (
    "this console plays recorded camera data: there is no robot to move "
    "(start it with --backend franka to act)"
)


class OfflineRobot:
    """No robot: every push is refused with the reason; nothing can be e-stopped."""

    def home(self) -> None:
        pass

    def check_push(self, push: object) -> None:
        raise TargetRefused(OFFLINE)

    def push(self, push: object) -> PushReport:
        raise TargetRefused(OFFLINE)

    def stop(self) -> None:
        pass

    def reset_stop(self) -> None:
        pass

    def estopped(self) -> bool:
        return False

    def state(self) -> str:
        return "offline (recorded camera, no robot)"

    def close(self) -> None:
        pass


def recorded_camera(path: Path) -> Camera:
    if path.is_dir():
        return FolderCamera(path)
    if path.suffix.lower() in RECORDING_SUFFIXES:
        return RealSenseCamera(recording=path)
    raise DeviceUnavailable(
        f"--camera {path}: give a folder of images or a RealSense recording ({', '.join(RECORDING_SUFFIXES)})"
    )


def open_recorded_rig(camera: str) -> Rig:
    if camera == "realsense":
        raise DeviceUnavailable("a live RealSense needs the robot it is mounted on: add --backend franka")
    return Rig("recorded", recorded_camera(Path(camera)), OfflineRobot(), TableGeometry())
