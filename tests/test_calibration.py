"""Hand-eye calibration on synthetic chessboard renders with a known tool_T_cam."""

import json

import numpy as np
import pytest

from robot.calibration import (
    CalibrationError,
    calibrate_from_views,
    load_calibration,
    rotation_angle_deg,
    save_calibration,
)
from robot.geometry import invert_pose

from .fakes import BOARD, INTRINSICS, TRUE_TOOL_T_CAM, views


@pytest.mark.parametrize("method", ["park", "tsai", "daniilidis"])
def test_hand_eye_recovers_a_known_tool_T_cam(method):
    images, poses = views(12, 30)
    _, result = calibrate_from_views(images, poses, BOARD, INTRINSICS, method)
    error = invert_pose(TRUE_TOOL_T_CAM) @ result.tool_T_cam
    assert rotation_angle_deg(error[:3, :3]) < 0.5
    assert np.linalg.norm(error[:3, 3]) < 0.002
    assert result.residual_mm < 2.0 and not result.warnings


def test_small_pose_rotations_warn():
    images, poses = views(8, 2.0, seed=1)
    _, result = calibrate_from_views(images, poses, BOARD, INTRINSICS)
    assert any("pose rotations are small" in w for w in result.warnings)


def test_inverted_robot_poses_are_caught():
    images, poses = views(10, 30, seed=2)
    with pytest.raises(CalibrationError, match="poses look inverted"):
        calibrate_from_views(images, [invert_pose(p) for p in poses], BOARD, INTRINSICS)


def test_intrinsics_can_be_estimated_from_the_same_views():
    images, poses = views(14, 35, seed=3)
    intrinsics, result = calibrate_from_views(images, poses, BOARD, None)
    assert intrinsics.fx == pytest.approx(INTRINSICS.fx, rel=0.02)
    error = invert_pose(TRUE_TOOL_T_CAM) @ result.tool_T_cam
    assert np.linalg.norm(error[:3, 3]) < 0.005


def test_calibration_file_round_trip(tmp_path):
    images, poses = views(6, 30, seed=4)
    intrinsics, result = calibrate_from_views(images, poses, BOARD, INTRINSICS)
    path = save_calibration(tmp_path / "calibration.json", intrinsics, result)
    loaded_intrinsics, tool_T_cam = load_calibration(path)
    assert loaded_intrinsics == intrinsics and np.allclose(tool_T_cam, result.tool_T_cam)
    (tmp_path / "bad.json").write_text(json.dumps({"intrinsics": {}}))
    with pytest.raises(CalibrationError, match="not a calibration file"):
        load_calibration(tmp_path / "bad.json")
