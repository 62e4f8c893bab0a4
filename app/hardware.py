"""Hardware backends for the console: the Franka + eye-in-hand RealSense, or recorded data.

- `--backend franka`: the Panda through panda-py (config file: hostname, workspace, speeds,
  press, home pose, finger) and the RealSense on its flange; frames carry
  base_T_cam = base_T_tool · tool_T_cam from the calibration file `mword calibrate` wrote.
- `--camera PATH` without a robot: a folder of images or a .db3/.bag recording played as the
  camera, with an `OfflineRobot` that refuses every push — offline analysis of real data.
"""

from __future__ import annotations

from pathlib import Path

from robot.calibration import CalibrationError, load_calibration
from robot.folder_camera import FolderCamera
from robot.geometry import TableGeometry
from robot.protocols import Camera, DeviceUnavailable, Push, PushReport, TargetRefused
from robot.realsense import RECORDING_SUFFIXES, RealSenseCamera

from .backends import Backend

DEFAULT_CALIBRATION = Path("static/calibration.json")


class OfflineRobot:
    """No robot: recorded frames are analysed and shown, every push is refused with the reason."""

    def home(self) -> None:
        pass

    def check_push(self, push: Push) -> None:
        raise TargetRefused("this console plays recorded camera data: there is no robot to move "
                            "(start it with --backend franka to act)")

    def push(self, push: Push) -> PushReport:
        self.check_push(push)
        raise AssertionError("unreachable")

    def stop(self) -> None:
        pass

    def estopped(self) -> bool:
        return False

    def reset_stop(self) -> None:
        pass

    def state(self) -> str:
        return "offline (recorded camera, no robot)"

    def close(self) -> None:
        pass


def recorded_camera(path: Path) -> Camera:
    if path.is_dir():
        return FolderCamera(path)
    if path.suffix.lower() in RECORDING_SUFFIXES:
        return RealSenseCamera(recording=path)
    raise DeviceUnavailable(f"--camera {path}: give a folder of images or a RealSense recording "
                            f"({', '.join(RECORDING_SUFFIXES)})")


def hardware_backend(robot: str, camera: str, robot_host: str | None, robot_config: str | None = None,
                     calibration: str | None = None) -> Backend:
    if robot == "sim":
        if camera == "realsense":
            raise DeviceUnavailable("a live RealSense needs the robot it is mounted on: add --backend franka")
        recorded = recorded_camera(Path(camera))
        return Backend("recorded", recorded, OfflineRobot(), TableGeometry())

    from robot.franka import FrankaConfig, FrankaRobot

    config = FrankaConfig.load(robot_config) if robot_config else FrankaConfig()
    if robot_host:
        config = FrankaConfig(**{**config.to_dict(), "hostname": robot_host})
    calibration_path = Path(calibration) if calibration else DEFAULT_CALIBRATION
    try:
        _, tool_T_cam = load_calibration(calibration_path)
    except CalibrationError as error:
        raise DeviceUnavailable(f"no usable hand-eye calibration ({error}); run `mword calibrate` first") from None
    arm = FrankaRobot(config)
    table = TableGeometry(config.table_z, config.cloth_thickness, config.finger_radius)
    try:
        if camera == "realsense":
            eye = RealSenseCamera(pose=lambda: arm.base_T_tool() @ tool_T_cam)
        else:
            eye = recorded_camera(Path(camera))
    except DeviceUnavailable:
        arm.close()
        raise
    arm.home()
    return Backend("franka", eye, arm, table)
