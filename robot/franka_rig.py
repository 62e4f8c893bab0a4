"""The lab rig: the Panda through panda-py and the RealSense on its flange (or a recording).

Frames carry base_T_cam = base_T_tool · tool_T_cam, with tool_T_cam from the calibration file that
`mword calibrate` wrote; without a usable calibration no pixel can be mapped onto the table, so
the rig is unavailable (and the console falls back to the simulated world).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

from .calibration import CalibrationError, load_calibration
from .protocols import Camera, DeviceUnavailable
from .realsense import RealSenseCamera
from .recorded import recorded_camera
from .rig import Rig, RigRequest

DEFAULT_CALIBRATION = Path("static/calibration.json")


def open_franka_rig(request: RigRequest, notice: Callable[[str], None] = print) -> Rig:
    from .franka import FrankaConfig, FrankaRobot

    config = FrankaConfig.load(request.robot_config) if request.robot_config else FrankaConfig()
    if request.robot_host:
        config = dataclasses.replace(config, hostname=request.robot_host)
    try:
        _, tool_T_cam = load_calibration(
            Path(request.calibration) if request.calibration else DEFAULT_CALIBRATION
        )
    except CalibrationError as error:
        raise DeviceUnavailable(
            f"no usable hand-eye calibration ({error}); run `mword calibrate` first"
        ) from None
    arm = FrankaRobot(config, progress=notice)  # "connecting … (waiting up to N s)" before the wait
    table = config.table
    try:
        eye: Camera
        if request.camera == "realsense":
            eye = RealSenseCamera(pose=lambda: arm.base_T_tool() @ tool_T_cam)
        else:
            eye = recorded_camera(Path(request.camera))
    except DeviceUnavailable:
        arm.close()
        raise
    arm.home()
    return Rig("franka", eye, arm, table)
