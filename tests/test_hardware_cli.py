"""Backend selection, `mword calibrate`, and the capture loop down to the device calls."""

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

import robot.franka
from app.calibrate import capture_views, orbit_poses
from robot.backends import open_rig
from robot.calibration import (
    CalibrationError,
    HandEyeResult,
    load_calibration,
    rotation_angle_deg,
    save_calibration,
)
from robot.folder_camera import FolderCamera
from robot.franka import FrankaConfig, FrankaRobot
from robot.geometry import invert_pose
from robot.protocols import Push, TargetRefused
from robot.recorded import OfflineRobot
from robot.rig import RigRequest

from .fakes import BOARD, INTRINSICS, TRUE_TOOL_T_CAM, FakePanda, views

ROOT = Path(__file__).resolve().parents[1]


def mword(*args):
    return subprocess.run(
        [sys.executable, "-m", "app.cli", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        check=False,
        timeout=120,
    )


def test_calibrate_from_a_saved_folder_writes_the_calibration_file(tmp_path):
    images, poses = views(10, 30, seed=5)
    entries = []
    for number, (image, pose) in enumerate(zip(images, poses, strict=True)):
        cv2.imwrite(str(tmp_path / f"view_{number:02d}.png"), image)
        entries.append({"image": f"view_{number:02d}.png", "base_T_tool": pose.tolist()})
    (tmp_path / "poses.json").write_text(json.dumps(entries))
    (tmp_path / "intrinsics.json").write_text(json.dumps(INTRINSICS.to_dict()))
    out = tmp_path / "calibration.json"
    run = mword(
        "calibrate",
        "--from",
        str(tmp_path),
        "--board",
        "9x6",
        "--square",
        str(BOARD.square),
        "--out",
        str(out),
    )
    assert run.returncode == 0, run.stderr
    assert "board consistency residual" in run.stdout and "WARNING" not in run.stdout
    _, tool_T_cam = load_calibration(out)
    error = invert_pose(TRUE_TOOL_T_CAM) @ tool_T_cam
    assert rotation_angle_deg(error[:3, :3]) < 0.5 and np.linalg.norm(error[:3, 3]) < 0.002


def test_calibrate_bad_input_is_one_clear_line(tmp_path):
    run = mword("calibrate", "--from", str(tmp_path))
    assert run.returncode == 2 and "no poses.json" in run.stderr and "Traceback" not in run.stderr
    run = mword("calibrate", "--from", str(tmp_path), "--board", "nine")
    assert run.returncode == 2 and "COLUMNSxROWS" in run.stderr


def test_the_capture_loop_moves_captures_and_returns_home_on_the_panda_stand_in(tmp_path):
    frames = tmp_path / "frames"
    frames.mkdir()
    images, _ = views(3, 20)
    for number, image in enumerate(images):
        cv2.imwrite(str(frames / f"{number}.png"), image)
    factory, made = FakePanda.factory()
    robot = FrankaRobot(FrankaConfig(), panda_factory=factory)
    panda = made["panda"]
    panda.position = np.array([0.45, 0.0, 0.45])
    out = tmp_path / "views"
    captured, _ = capture_views(robot, FolderCamera(frames), out, count=6, tilt_deg=20, settle_s=0)
    assert len(panda.targets("move_to_pose")) == 6 and len(captured) == 6
    assert [n for n in panda.names() if n.startswith("move_to")][-1] == "move_to_joint_position"  # back home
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


@pytest.fixture
def calibration_file(tmp_path):
    """A valid calibration file, so the fallback under test is the device's, not the file's."""
    result = HandEyeResult(TRUE_TOOL_T_CAM, "park", 12, 0.3, 0.05, 30.0)
    return str(save_calibration(tmp_path / "calibration.json", INTRINSICS, result))


def test_absent_hardware_falls_back_to_the_sim_with_one_line():
    notices = []
    backend = open_rig(RigRequest("franka", "realsense", "127.0.0.1"), notices.append)
    try:
        assert backend.name == "sim"
        assert (
            len(notices) == 1 and "falling back to the simulated world" in notices[0]
        )  # no calibration: no connect
    finally:
        backend.close()


def test_an_absent_robot_with_a_valid_calibration_gives_one_line_and_the_sim(calibration_file):
    notices = []
    backend = open_rig(
        RigRequest("franka", "realsense", "127.0.0.1", calibration=calibration_file), notices.append
    )
    try:
        assert backend.name == "sim" and len(notices) == 2  # the connect's progress line, then the reason
        assert notices[0] == "connecting to the Franka at 127.0.0.1 (waiting up to 3 s)…"
        assert (
            "no Franka reachable at 127.0.0.1" in notices[1]
            and "falling back to the simulated world" in notices[1]
        )
    finally:
        backend.close()


def test_an_absent_camera_with_a_robot_and_a_valid_calibration_gives_one_line_and_the_sim(
    calibration_file, monkeypatch
):
    made = {}
    monkeypatch.setattr(
        robot.franka,
        "connect_panda",
        lambda host, timeout_s, progress: made.setdefault("panda", FakePanda(host)),
    )
    notices = []
    backend = open_rig(
        RigRequest("franka", "realsense", "franka.lab", calibration=calibration_file), notices.append
    )
    try:
        assert made["panda"].hostname == "franka.lab"  # the robot was there; the camera was not
        assert backend.name == "sim" and len(notices) == 1
        assert "RealSense" in notices[0] and "falling back to the simulated world" in notices[0]
        assert not made["panda"].commands  # nothing moved before the camera was found missing
    finally:
        backend.close()


def test_a_calibration_file_with_a_non_rigid_tool_T_cam_is_refused(calibration_file, tmp_path):
    data = json.loads(Path(calibration_file).read_text())
    data["tool_T_cam"] = (
        np.array(data["tool_T_cam"]) @ np.diag([1.5, 1.0, 1.0, 1.0])
    ).tolist()  # scaled, sheared
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    with pytest.raises(CalibrationError, match="tool_T_cam is not a rigid transform"):
        load_calibration(bad)
    notices = []
    backend = open_rig(RigRequest("franka", "realsense", "127.0.0.1", calibration=str(bad)), notices.append)
    try:
        assert backend.name == "sim" and "not a rigid transform" in notices[0]
    finally:
        backend.close()


@pytest.mark.parametrize(
    "text,message",
    [
        ("{", "cannot read the Franka config"),
        ('{"press_depth": 0.5}', "press_depth 0.5 m is outside"),
        ('{"lift": "high"}', "Expected `float`, got `str`"),
    ],
)
def test_a_bad_robot_config_is_one_line_from_the_cli(tmp_path, text, message):
    path = tmp_path / "franka.json"
    path.write_text(text)
    run = mword("serve", "--backend", "franka", "--robot-config", str(path), "--port", "0")
    assert run.returncode == 2 and "Traceback" not in run.stderr
    assert run.stderr.count("\n") == 1 and message in run.stderr and str(path) in run.stderr


def test_a_garbage_poses_file_for_calibrate_is_one_line(tmp_path):
    (tmp_path / "poses.json").write_text('[{"image": "view_00.png", "base_T_tool": "identity"}]')
    cv2.imwrite(str(tmp_path / "view_00.png"), np.zeros((10, 10, 3), np.uint8))
    run = mword("calibrate", "--from", str(tmp_path))
    assert run.returncode == 2 and "Traceback" not in run.stderr and "base_T_tool" in run.stderr


def test_a_recorded_camera_without_a_robot_is_offline_analysis(tmp_path):
    images, _ = views(1, 20)
    cv2.imwrite(str(tmp_path / "0.png"), images[0])
    backend = open_rig(RigRequest("sim", str(tmp_path)), print)
    assert backend.name == "recorded" and isinstance(backend.robot, OfflineRobot)
    assert backend.camera.read().image.shape == images[0].shape
    with pytest.raises(TargetRefused, match="no robot to move"):
        backend.robot.check_push(Push.of((0.5, 0.0, 0.023), (1.0, 0.0), 0.05))


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--board", "0x-1"], "board 0x-1: give inner corners COLUMNSxROWS, each 3 to 60"),
        (["--board", "9x6", "--square", "nan"], "square nan"),
        (["--board", "9x6", "--square", "-1"], "square -1.0"),
        (["--views", "0"], "--views 0: capture 3 to 50 views"),
        (["--views", "100000"], "--views 100000"),
        (["--tilt", "nan"], "--tilt nan"),
        (["--tilt", "-5"], "--tilt -5.0"),
        (["--tilt", "1000"], "--tilt 1000.0"),
    ],
)
def test_calibrate_refuses_implausible_board_and_capture_arguments_before_any_device(argv, message):
    run = mword("calibrate", "--robot-host", "192.0.2.1", *argv)  # no robot is ever reached
    assert run.returncode == 2 and message in run.stderr, run.stderr
    assert len(run.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda data: data["tool_T_cam"][0].__setitem__(3, 100.0), "puts the camera 100 m from the flange"),
        (lambda data: data["intrinsics"].update(fx=1e6, fy=1e6), "focal length"),
        (lambda data: data["intrinsics"].update(cx=1e9), "principal point"),
    ],
    ids=["100-m-offset", "1e6-px-focal", "cx-1e9"],
)
def test_an_implausible_calibration_file_is_refused_in_one_line(tmp_path, calibration_file, change, message):
    data = json.loads(Path(calibration_file).read_text())
    change(data)
    path = tmp_path / "odd.json"
    path.write_text(json.dumps(data))
    with pytest.raises(CalibrationError, match=message) as refused:
        load_calibration(path)
    assert "\n" not in str(refused.value)


def test_a_folder_given_as_the_calibration_or_robot_config_file_is_named_as_a_folder(tmp_path):
    with pytest.raises(CalibrationError, match="is a folder"):
        load_calibration(tmp_path)
    run = mword("serve", "--backend", "franka", "--robot-config", str(tmp_path), "--port", "0")
    assert run.returncode == 2 and f"{tmp_path} is a folder; give the Franka config file" in run.stderr
