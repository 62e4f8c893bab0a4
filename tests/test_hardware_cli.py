"""Backend selection, `mword calibrate`, and the capture loop down to the device calls."""

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.calibrate import capture_views, orbit_poses
from robot.calibration import load_calibration, rotation_angle_deg
from robot.folder_camera import FolderCamera
from robot.franka import FrankaConfig, FrankaRobot
from robot.geometry import invert_pose
from robot.protocols import TargetRefused
from robot.recorded import OfflineRobot
from robot.rig import RigRequest, open_rig

from .test_calibration import BOARD, INTRINSICS, TRUE_TOOL_T_CAM, views
from .test_franka import RecordingPanda

ROOT = Path(__file__).resolve().parents[1]


def mword(*args):
    return subprocess.run([sys.executable, "-m", "app.cli", *args], capture_output=True, text=True, cwd=ROOT,
                          timeout=120)


def test_calibrate_from_a_saved_folder_writes_the_calibration_file(tmp_path):
    images, poses = views(10, 30, seed=5)
    entries = []
    for number, (image, pose) in enumerate(zip(images, poses)):
        cv2.imwrite(str(tmp_path / f"view_{number:02d}.png"), image)
        entries.append({"image": f"view_{number:02d}.png", "base_T_tool": pose.tolist()})
    (tmp_path / "poses.json").write_text(json.dumps(entries))
    (tmp_path / "intrinsics.json").write_text(json.dumps(INTRINSICS.to_dict()))
    out = tmp_path / "calibration.json"
    run = mword("calibrate", "--from", str(tmp_path), "--board", "9x6", "--square", str(BOARD.square), "--out", str(out))
    assert run.returncode == 0, run.stderr
    assert "board consistency residual" in run.stdout and "WARNING" not in run.stdout
    intrinsics, tool_T_cam = load_calibration(out)
    error = invert_pose(TRUE_TOOL_T_CAM) @ tool_T_cam
    assert rotation_angle_deg(error[:3, :3]) < 0.5 and np.linalg.norm(error[:3, 3]) < 0.002


def test_calibrate_bad_input_is_one_clear_line(tmp_path):
    run = mword("calibrate", "--from", str(tmp_path))
    assert run.returncode == 2 and "no poses.json" in run.stderr and "Traceback" not in run.stderr
    run = mword("calibrate", "--from", str(tmp_path), "--board", "nine")
    assert run.returncode == 2 and "COLUMNSxROWS" in run.stderr


def test_the_capture_loop_moves_captures_and_returns_home_on_a_recording_stand_in_for_panda(tmp_path):
    frames = tmp_path / "frames"
    frames.mkdir()
    images, _ = views(3, 20)
    for number, image in enumerate(images):
        cv2.imwrite(str(frames / f"{number}.png"), image)
    holder = {}
    robot = FrankaRobot(FrankaConfig(), panda_factory=lambda host: holder.setdefault("panda", RecordingPanda(host)))
    panda = holder["panda"]
    panda.position = np.array([0.45, 0.0, 0.45])
    out = tmp_path / "views"
    captured, poses = capture_views(robot, FolderCamera(frames), out, count=6, tilt_deg=20, settle_s=0)
    moves = [entry for entry in panda.log if entry[0] == "move_to_pose"]
    assert len(moves) == 6 and len(captured) == 6
    assert [entry[0] for entry in panda.log][-1] == "move_to_joint_position"  # back to the observation pose
    index = json.loads((out / "poses.json").read_text())
    assert [entry["image"] for entry in index] == [f"view_{n:02d}.png" for n in range(6)]
    assert all((out / entry["image"]).is_file() for entry in index)


def test_orbit_poses_tilt_about_the_board_point():
    home = np.eye(4)
    home[:3, :3] = np.diag([1.0, -1.0, -1.0])
    home[:3, 3] = [0.45, 0.0, 0.5]
    for pose in orbit_poses(home, 8, 20, 0.45):
        assert pose[:3, 3] + pose[:3, 2] * 0.45 == pytest.approx([0.45, 0.0, 0.05])
        assert 11 < rotation_angle_deg(home[:3, :3].T @ pose[:3, :3]) < 21


def test_absent_hardware_falls_back_to_the_sim_with_one_line():
    notices = []
    backend = open_rig(RigRequest("franka", "realsense", "127.0.0.1"), notices.append)
    try:
        assert backend.name == "sim"
        assert len(notices) == 1 and "falling back to the simulated world" in notices[0]
    finally:
        backend.close()


def test_a_recorded_camera_without_a_robot_is_offline_analysis(tmp_path):
    images, _ = views(1, 20)
    cv2.imwrite(str(tmp_path / "0.png"), images[0])
    backend = open_rig(RigRequest("sim", str(tmp_path)), print)
    assert backend.name == "recorded" and isinstance(backend.robot, OfflineRobot)
    assert backend.camera.read().image.shape == images[0].shape
    with pytest.raises(TargetRefused, match="no robot to move"):
        backend.robot.check_push(None)
