"""Hand-eye calibration on synthetic chessboard renders with a known tool_T_cam."""

import json

import cv2
import numpy as np
import pytest

from robot.calibration import (
    CalibrationError,
    Chessboard,
    calibrate_from_views,
    load_calibration,
    rotation_angle_deg,
    save_calibration,
)
from robot.geometry import CameraIntrinsics, invert_pose, make_pose

BOARD = Chessboard(9, 6, 0.025)
INTRINSICS = CameraIntrinsics(960, 720, 900.0, 900.0, 479.5, 359.5)
TRUE_TOOL_T_CAM = make_pose(cv2.Rodrigues(np.array([0.03, -0.02, np.pi / 2]))[0], [0.05, -0.03, 0.04])
BASE_T_TARGET = make_pose(cv2.Rodrigues(np.array([0.0, 0.0, 0.3]))[0], [0.45, -0.08, 0.0])
PIXELS_PER_METRE, MARGIN = 4000, 200


def board_texture() -> np.ndarray:
    size = (int((BOARD.rows + 1) * BOARD.square * PIXELS_PER_METRE) + 2 * MARGIN,
            int((BOARD.columns + 1) * BOARD.square * PIXELS_PER_METRE) + 2 * MARGIN)
    texture = np.full(size, 255, np.uint8)
    step = BOARD.square * PIXELS_PER_METRE
    for a in range(-1, BOARD.columns):
        for b in range(-1, BOARD.rows):
            if (a + b) % 2 == 0:
                x0, y0 = MARGIN + (a + 1) * step, MARGIN + (b + 1) * step
                texture[int(y0):int(y0 + step), int(x0):int(x0 + step)] = 0
    return texture


def render_view(cam_T_target: np.ndarray, texture: np.ndarray) -> np.ndarray:
    """Board plane z = 0 seen through K: pixel ~ K [r1 r2 t] (X, Y, 1)."""
    board_to_image = INTRINSICS.K @ np.column_stack([cam_T_target[:3, 0], cam_T_target[:3, 1], cam_T_target[:3, 3]])
    offset = MARGIN + BOARD.square * PIXELS_PER_METRE  # texture pixel of the first inner corner
    texture_to_board = np.array([[1 / PIXELS_PER_METRE, 0, -offset / PIXELS_PER_METRE],
                                 [0, 1 / PIXELS_PER_METRE, -offset / PIXELS_PER_METRE], [0, 0, 1]])
    grey = cv2.warpPerspective(texture, board_to_image @ texture_to_board, (INTRINSICS.width, INTRINSICS.height),
                               flags=cv2.INTER_AREA, borderValue=180)
    return cv2.cvtColor(cv2.GaussianBlur(grey, (3, 3), 0), cv2.COLOR_GRAY2BGR)


def look_at(eye: np.ndarray, target: np.ndarray, roll: float) -> np.ndarray:
    """base_T_cam (OpenCV camera frame) at `eye` looking at `target`."""
    z = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    rotation = np.column_stack([x, y, z]) @ cv2.Rodrigues(np.array([0, 0, roll]))[0]
    return make_pose(rotation, eye)


def views(count: int, tilt_deg: float, seed: int = 0):
    rng = np.random.default_rng(seed)
    centre = BASE_T_TARGET[:3, :3] @ [BOARD.columns * BOARD.square / 2, BOARD.rows * BOARD.square / 2, 0] + BASE_T_TARGET[:3, 3]
    texture = board_texture()
    images, poses = [], []
    for _ in range(count):
        tilt = np.radians(tilt_deg) * rng.uniform(0.5, 1.0)
        azimuth = rng.uniform(0, 2 * np.pi)
        eye = centre + 0.45 * np.array([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), np.cos(tilt)])
        base_T_cam = look_at(eye, centre, rng.uniform(-0.3, 0.3) * tilt_deg / 25)
        poses.append(base_T_cam @ invert_pose(TRUE_TOOL_T_CAM))
        images.append(render_view(invert_pose(base_T_cam) @ BASE_T_TARGET, texture))
    return images, poses


@pytest.mark.parametrize("method", ["park", "tsai", "daniilidis"])
def test_hand_eye_recovers_a_known_tool_T_cam(method):
    images, poses = views(12, 30)
    intrinsics, result = calibrate_from_views(images, poses, BOARD, INTRINSICS, method)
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
