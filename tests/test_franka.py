"""The Franka backend on a faithful stand-in for `panda_py.Panda` (tests/fakes.py) with the real
panda-py kinematics, trajectories and controller objects: the drag really streams, the e-stop
ends it at the next tick, faults and refusals are clear, configs are range-checked."""

import json
import shutil
import socket
import time
from pathlib import Path

import cv2
import numpy as np
import panda_py
import pytest
from panda_py import controllers

import robot.franka
from app.actions import PixelAction
from app.engine import EngineBusy, StopRule, TrialConfig, TrialEngine
from app.records import StopCode
from app.session import load_session
from perception.errors import ConfigError
from robot.backends import open_rig
from robot.calibration import HandEyeResult, save_calibration
from robot.folder_camera import FolderCamera
from robot.franka import FrankaConfig, FrankaRobot
from robot.franka_frames import F_T_HAND, FLANGE_F_T_EE, FRANKA_HAND_F_T_EE
from robot.geometry import invert_pose, make_pose, project_points
from robot.protocols import DeviceUnavailable, Push, RobotFault, TargetRefused
from robot.rig import Rig, RigRequest
from robot.workspace import MAX_PRESS_DEPTH

from .fakes import INTRINSICS, TRUE_TOOL_T_CAM, FakeContext, FakePanda

ROOT = Path(__file__).resolve().parents[1]
CONFIG = FrankaConfig(hostname="franka.lab")
REST_Z = CONFIG.table_z + CONFIG.cloth_thickness + CONFIG.finger_radius
POINT = (0.5, 0.05, REST_Z)
PUSH = Push.of(POINT, (1.0, 0.0), 0.08)


def connect(config: FrankaConfig = CONFIG, **options) -> tuple[FrankaRobot, FakePanda]:
    """A FrankaRobot on a FakePanda whose cloth stops the finger at its resting height."""
    options.setdefault("floor_z", config.table.finger_center_z)
    options.setdefault("F_T_EE", config.F_T_EE)
    options.setdefault("flange_to_ball", config.flange_to_ball)
    factory, made = FakePanda.factory(**options)
    robot = FrankaRobot(
        config,
        panda_factory=factory,
        impedance_controller=lambda **kwargs: made["panda"].impedance_controller(**kwargs),
    )
    return robot, made["panda"]


def ball_at(q: np.ndarray, flange_to_ball: float = CONFIG.flange_to_ball) -> np.ndarray:
    """The ball centre at joint angles q: panda-py's fk gives the hand's tool point, not the flange."""
    flange = panda_py.fk(q) @ invert_pose(F_T_HAND)
    return flange[:3, 3] + flange[:3, 2] * flange_to_ball


def test_the_stand_in_keeps_panda_py_context_and_error_semantics():
    panda = FakePanda("franka.lab")
    bare = panda.create_context(frequency=1000.0, max_runtime=2.0)
    assert not bare.ok()  # no `with`: the clock counts from its epoch, so max_runtime is long past
    with panda.create_context(frequency=1000.0, max_runtime=0.01) as ctx:
        ticks = 0
        while ctx.ok():
            ticks += 1
    assert ticks == 10 and ctx.time == pytest.approx(0.01)
    assert panda.raise_error() is None  # no error pending: returns normally
    panda.inject_control_error("libfranka: reflex")
    with pytest.raises(RuntimeError, match="reflex"):
        panda.raise_error()
    assert panda.raise_error() is None  # raising consumed it
    assert isinstance(bare, FakeContext)


def test_connect_sets_collision_thresholds_explicitly():
    _, panda = connect()
    assert panda.log[0] == ("connect", "franka.lab")
    name, thresholds = panda.log[1]
    assert name == "set_collision_behavior"
    assert list(thresholds[1]) == list(CONFIG.torque_thresholds) and list(thresholds[3]) == list(
        CONFIG.force_thresholds
    )


def test_the_drag_streams_impedance_targets_from_contact_start_to_end_at_the_press_depth():
    robot, panda = connect()
    report = robot.push(PUSH)
    pressed_z = REST_Z - CONFIG.press_depth
    targets = panda.targets("set_control")
    duration = next(e for e in panda.log if e[0] == "create_context")[2]
    assert len(targets) == pytest.approx(duration * CONFIG.control_frequency, abs=2)  # every tick streamed
    contact = np.array([t.ball for t in targets if t.ball[2] <= pressed_z + 1e-4])
    assert contact[:, 2] == pytest.approx(pressed_z, abs=1e-4)
    assert contact[0, :2] == pytest.approx(POINT[:2], abs=1e-3)
    assert contact[-1, :2] == pytest.approx(PUSH.end[:2], abs=1e-3)
    assert np.all(np.diff(contact[:, 0]) >= -1e-9) and contact[:, 1] == pytest.approx(POINT[1], abs=1e-9)
    assert len(contact) > 0.25 * len(targets)  # the drag is a quarter of the loop or more, not a blip
    assert all(t.orientation_xyzw == pytest.approx([1.0, 0.0, 0.0, 0.0]) for t in targets)
    # The report says where the finger was at the end of the contact (it lags the target), not the plan.
    assert report.end[0] == pytest.approx(PUSH.end[0], abs=0.005) and report.end[0] != PUSH.end[0]
    assert report.end[2] == pytest.approx(REST_Z, abs=1e-6)  # the cloth held it up
    assert report.message == "pushed" and not report.stopped and robot.state() == "idle"


def test_push_command_sequence():
    robot, panda = connect()
    robot.push(PUSH)
    sequence = [
        n
        for n in panda.names()
        if n
        in ("move_to_pose", "start_controller", "create_context", "stop_controller", "move_to_joint_position")
    ]
    assert sequence == [
        "move_to_pose",
        "start_controller",
        "create_context",
        "stop_controller",
        "move_to_joint_position",
    ]
    _, positions, orientations, speed = next(e for e in panda.log if e[0] == "move_to_pose")
    assert panda.targets("move_to_pose")[0].ball == pytest.approx(np.add(POINT, [0, 0, CONFIG.lift]))
    assert positions[0] == pytest.approx(np.add(POINT, [0, 0, CONFIG.lift + 0.16]))  # the hand's tool point
    assert orientations[0] == pytest.approx([1.0, 0.0, 0.0, 0.0])  # scalar-last quaternion, tool down, yaw 0
    assert speed == CONFIG.move_speed_factor
    controller = next(e[1] for e in panda.log if e[0] == "start_controller")
    assert isinstance(controller, controllers.CartesianImpedance)
    frequency, runtime = next(e[1:] for e in panda.log if e[0] == "create_context")
    assert frequency == CONFIG.control_frequency and runtime > 0.5
    home = next(e[1] for e in panda.log if e[0] == "move_to_joint_position")
    assert home[0] == pytest.approx(CONFIG.home_joints)


def test_the_plan_uses_the_real_panda_kinematics():
    robot, _ = connect()
    plan = robot.plan_push(PUSH)
    assert len(plan.joint_solutions) == 4
    for q, target in zip(plan.joint_solutions, plan.targets, strict=True):
        assert ball_at(q) == pytest.approx(target, abs=1e-3)
        assert panda_py.fk(q)[:3, 2] == pytest.approx([0, 0, -1], abs=1e-6)  # tool z points down
    assert plan.targets[1][2] == pytest.approx(REST_Z - CONFIG.press_depth)


def test_a_push_near_the_base_turns_the_wrist_instead_of_being_refused():
    near_base = Push.of((0.27, 0.05, REST_Z), (0.0, 1.0), 0.05)
    fixed_yaw, _ = connect()
    fixed_yaw.reach.yaws = (0.0,)
    with pytest.raises(TargetRefused, match="out of the Panda's reach"):
        fixed_yaw.plan_push(near_base)
    robot, panda = connect()
    plan = robot.plan_push(near_base)
    rotation = panda_py.fk(plan.joint_solutions[0])[:3, :3]
    assert rotation[:, 2] == pytest.approx([0, 0, -1], abs=1e-6)
    assert np.degrees(np.arctan2(rotation[1, 0], rotation[0, 0])) == pytest.approx(45.0, abs=1e-3)
    for q, target in zip(plan.joint_solutions, plan.targets, strict=True):
        assert panda_py.fk(q)[:3, :3] == pytest.approx(rotation, abs=1e-6)  # one yaw for the whole push
        assert ball_at(q) == pytest.approx(target, abs=1e-3)
    robot.push(near_base)
    assert panda.targets("move_to_pose")[0].orientation_xyzw == pytest.approx(plan.orientation_xyzw)
    assert plan.orientation_xyzw == pytest.approx([np.cos(np.pi / 8), np.sin(np.pi / 8), 0.0, 0.0])
    assert all(t.orientation_xyzw == pytest.approx(plan.orientation_xyzw) for t in panda.targets())


@pytest.mark.parametrize(
    "point,distance,message",
    [
        ((0.95, 0.0, REST_Z), 0.05, "outside the workspace"),
        ((0.5, 0.0, REST_Z), 0.6, "outside the workspace"),
        ((0.78, 0.34, REST_Z), 0.01, "reach"),
        ((0.5, 0.0, REST_Z - 0.015), 0.05, "below the table"),
    ],
)
def test_refused_targets_send_nothing(point, distance, message):
    robot, panda = connect()
    before = list(panda.log)
    with pytest.raises(TargetRefused, match=message):
        robot.push(Push.of(point, (1.0, 0.0), distance))
    assert panda.log == before and not panda.commands


def test_e_stop_in_the_control_loop_ends_it_at_the_next_tick_and_reports_where_the_finger_stopped():
    robot, panda = connect()
    panda.at_tick[1500] = robot.stop  # the operator's e-stop, mid-drag
    report = robot.push(PUSH)
    streamed = panda.targets("set_control")
    assert max(t.tick for t in streamed) == 1500  # nothing was sent after the tick the stop came in
    assert report.stopped and "e-stop" in report.message and robot.state() == "stopped (e-stop)"
    assert report.end == pytest.approx(tuple(panda.ball()))
    assert POINT[0] < report.end[0] < PUSH.end[0] - 0.01  # where it stopped, not the planned end
    assert "move_to_joint_position" not in panda.names()  # the arm stays where the e-stop caught it
    assert robot.estopped()
    with pytest.raises(TargetRefused, match="e-stop"):
        robot.push(PUSH)
    robot.reset_stop()
    assert not robot.estopped() and robot.state() == "idle"
    before = len(panda.targets())
    assert robot.push(PUSH).message == "pushed"  # the stop's pending libfranka error did not fail it
    assert len(panda.targets()) - before > 1000


def test_e_stop_during_the_approach_reports_a_stop_before_contact():
    robot, panda = connect()
    panda.during_move["move_to_pose"] = robot.stop
    report = robot.push(PUSH)
    assert report.stopped and "before the finger touched" in report.message
    assert "start_controller" not in panda.names() and not panda.targets()
    robot.reset_stop()
    assert robot.push(PUSH).message == "pushed"


def test_an_e_stop_between_the_check_and_the_motion_moves_nothing(monkeypatch):
    robot, panda = connect()
    plan_push = robot.plan_push

    def plan_then_e_stop(push):
        plan = plan_push(push)
        robot.stop()  # the operator's e-stop lands right after the check passed
        return plan

    monkeypatch.setattr(robot, "plan_push", plan_then_e_stop)
    report = robot.push(PUSH)
    assert report.stopped and not panda.commands and robot.state() == "stopped (e-stop)"


def test_a_move_that_returns_false_without_a_libfranka_error_is_a_clear_fault():
    robot, panda = connect(move_to_pose_result="short")
    with pytest.raises(
        RobotFault,
        match="moving above the operation point did not reach its goal and libfranka reported no error",
    ):
        robot.push(PUSH)
    assert "start_controller" not in panda.names() and robot.state().startswith("fault")


def test_a_failed_move_raises_the_libfranka_error_as_a_fault():
    robot, panda = connect(move_to_pose_result="error")
    with pytest.raises(RobotFault, match="moving above the operation point failed: libfranka: .*reflex"):
        robot.push(PUSH)
    assert "raise_error" in panda.names() and "start_controller" not in panda.names()
    robot.reset_stop()
    assert panda.names()[-1] == "automatic_error_recovery" and robot.state() == "idle"


def test_a_control_loop_error_surfaces_and_the_controller_stops():
    robot, panda = connect()
    panda.at_tick[100] = panda.inject_control_error
    with pytest.raises(RobotFault, match="control loop stopped: libfranka: Move command aborted"):
        robot.push(PUSH)
    assert "stop_controller" in panda.names()[-3:] and robot.state().startswith("fault")
    assert "move_to_joint_position" not in panda.names()


@pytest.mark.parametrize(
    "result,message", [("short", "did not reach its goal"), ("error", "failed: libfranka")]
)
def test_failed_homing_after_the_drag_is_a_fault(result, message):
    robot, panda = connect(homing_result=result)
    with pytest.raises(RobotFault, match=f"moving to the observation pose {message}"):
        robot.push(PUSH)
    assert len(panda.targets()) > 1000 and robot.state().startswith("fault")


def test_failed_recovery_is_a_fault_naming_desk():
    robot, panda = connect(move_to_pose_result="error", recovery_fails=True)
    with pytest.raises(RobotFault):
        robot.push(PUSH)
    with pytest.raises(RobotFault, match="automatic error recovery failed: libfranka: .*use Desk"):
        robot.reset_stop()
    assert robot.state().startswith("fault") and "automatic_error_recovery" not in panda.names()


def test_a_second_push_while_one_runs_is_refused_by_the_engines_one_gate(franka_engine):
    """The robot keeps no busy flag of its own: the engine's gate is the one, on the Franka too."""
    engine, _, panda, action = franka_engine
    refusals = []

    def second_push():
        try:
            engine.execute(action)
        except EngineBusy as refusal:
            refusals.append(str(refusal))

    panda.at_tick[500] = second_push
    record = engine.execute(action)
    assert record.robot.message == "pushed" and engine.trial.steps == 1
    assert len(refusals) == 1 and "busy (pushing)" in refusals[0]
    assert len(panda.targets("move_to_pose")) == 1  # one approach: one push moved


def test_move_to_flange_uses_the_in_limit_ik_check():
    robot, panda = connect()
    hand_view = make_pose(
        cv2.Rodrigues(np.array([-0.53, 0.26, -1.32]))[0] @ np.diag([1.0, -1.0, -1.0]), [0.458, 0.123, 0.473]
    )  # a 31° tilted calibration view of the hand's tool point (panda-py's IK frame)
    q = np.array(CONFIG.home_joints)
    assert any(
        np.all(np.isfinite(s)) for s in panda_py.ik_full(hand_view, q, q[6])
    )  # finite, but only out of limits
    with pytest.raises(TargetRefused, match="out of the Panda's reach within its joint limits"):
        robot.move_to_flange(hand_view @ invert_pose(F_T_HAND))
    assert not panda.commands
    reachable = make_pose(
        cv2.Rodrigues(np.array([0.2, -0.1, 0.0]))[0] @ np.diag([1.0, -1.0, -1.0]), [0.45, 0.0, 0.45]
    )
    robot.move_to_flange(reachable)
    assert panda.position == pytest.approx(reachable[:3, 3])  # the flange went there, not Desk's EE
    assert robot.base_T_tool() == pytest.approx(reachable)


def test_connecting_to_an_absent_robot_is_one_clear_error():
    began = time.monotonic()
    with pytest.raises(DeviceUnavailable, match="no Franka reachable at 127.0.0.1 .*FCI"):
        FrankaRobot(FrankaConfig(hostname="127.0.0.1"))
    assert time.monotonic() - began < 5


@pytest.fixture
def silent_franka_port():
    """Something on 127.0.0.1 that accepts libfranka's TCP connection (port 1337) and never answers —
    what an unroutable address behind a proxy, or the wrong machine, looks like to libfranka."""
    listener = socket.socket()
    try:
        listener.bind(("127.0.0.1", 1337))
    except OSError:
        listener.close()
        pytest.skip("port 1337 is in use here")
    listener.listen()
    yield
    listener.close()  # libfranka's abandoned attempt then fails at once


def test_a_robot_host_that_never_answers_times_out_with_progress_and_one_line(silent_franka_port):
    lines = []
    began = time.monotonic()
    with pytest.raises(
        DeviceUnavailable, match="no Franka reachable at 127.0.0.1: libfranka got no answer within 0.5 s"
    ):
        FrankaRobot(FrankaConfig(hostname="127.0.0.1", connect_timeout_s=0.5), progress=lines.append)
    assert time.monotonic() - began < 2.0
    assert lines == ["connecting to the Franka at 127.0.0.1 (waiting up to 0.5 s)…"]


def test_the_config_file_round_trips_and_bad_files_are_one_line(tmp_path):
    path = tmp_path / "franka.json"
    path.write_text(json.dumps({**CONFIG.to_dict(), "hostname": "10.0.0.2"}))
    loaded = FrankaConfig.load(path)
    assert loaded.hostname == "10.0.0.2" and loaded.home_joints == CONFIG.home_joints
    assert FrankaConfig.load(ROOT / "static" / "franka.json") == FrankaConfig()
    for text, message in [
        ('{"hostnmae": "x"}', "unknown key hostnmae"),
        ('{"lift": "5 cm"}', r"\$.lift"),
        ("{", "cannot read"),
        ('{"torque_thresholds": [1, 2]}', "needs 7 values"),
    ]:
        path.write_text(text)
        with pytest.raises(ConfigError, match=message) as error:
            FrankaConfig.load(path)
        assert str(path) in str(error.value) and "\n" not in str(error.value)


@pytest.mark.parametrize(
    "key,value,limit",
    [
        ("press_depth", 0.5, f"[0, {MAX_PRESS_DEPTH:g}] m"),
        ("press_depth", -0.01, "[0, 0.02] m"),
        ("lift", 0.0, "[0.01, 0.2] m"),
        ("move_speed_factor", 5.0, "(0, 0.5]"),
        ("drag_speed_factor", 0.0, "(0, 0.2]"),
        ("stiffness_z", 1e5, "(0, 3000] N/m"),
        ("stiffness_rotation", -1.0, "(0, 300] Nm/rad"),
        ("torque_thresholds", (1e6,) * 7, "(0, 100] Nm"),
        ("force_thresholds", (30.0,) * 5 + (float("nan"),), "(0, 100] N"),
        ("control_frequency", 5000.0, "[100, 1000] Hz"),
        ("home_joints", (0.0, 0.0, 0.0, 0.5, 0.0, 1.5, 0.7), "joint 4"),
        ("workspace_lower", (0.9, -0.35, 0.0), "workspace box is empty"),
        ("flange_to_ball", 2.0, "[0.02, 0.5] m"),
    ],
)
def test_franka_config_values_are_range_checked(key, value, limit):
    with pytest.raises(ConfigError, match=key.split("_")[0] if key.startswith("workspace") else key) as error:
        FrankaConfig(**{**CONFIG.to_dict(), key: value})
    assert limit in str(error.value)


def test_a_press_that_would_trip_the_force_threshold_is_refused():
    with pytest.raises(ConfigError, match="stiffness_z × press_depth = 40 N.*z force threshold"):
        FrankaConfig(stiffness_z=2000.0, press_depth=0.02)


def engine_on_the_franka(tmp_path) -> tuple[TrialEngine, FrankaRobot, FakePanda, PixelAction]:
    """The trial engine on the FrankaRobot + stand-in with a folder camera showing the sample cloth
    (never flat: the folder shows one image), and a 6 cm push along x from (0.5, 0) as pixels."""
    frames = tmp_path / "camera"
    frames.mkdir()
    shutil.copy(ROOT / "static" / "sample_cloth.png", frames / "0.png")
    camera = FolderCamera(frames)
    robot, panda = connect()
    never_flat = TrialConfig(stop=StopRule(target_relative_coverage=1.5))
    engine = TrialEngine(
        Rig("franka", camera, robot, CONFIG.table), never_flat, sessions_root=tmp_path / "sessions"
    )
    z = CONFIG.table.cloth_top_z
    pixels = project_points(camera.intrinsics, camera.base_T_cam, np.array([[0.5, 0.0, z], [0.56, 0.0, z]]))
    start, end = (tuple(float(v) for v in point) for point in pixels)
    return engine, robot, panda, PixelAction(start, end, "human")


@pytest.fixture
def franka_engine(tmp_path):
    """`engine_on_the_franka` with the flat reference captured and a trial started."""
    engine, robot, panda, action = engine_on_the_franka(tmp_path)
    engine.capture_reference()
    engine.start_trial("human")
    yield engine, robot, panda, action
    engine.close()


def test_the_engine_records_a_normal_step_and_a_fault_step_on_the_franka(franka_engine):
    engine, _, panda, action = franka_engine
    engine.execute(action)
    panda.at_tick[200] = panda.inject_control_error
    with pytest.raises(RobotFault, match="reflex"):
        engine.execute(action)
    steps = load_session(engine.trial.folder).steps
    pushed, faulted = steps[1], steps[2]
    assert pushed.robot.message == "pushed" and pushed.fault is None and not pushed.estopped
    assert pushed.action.metres.distance == pytest.approx(0.06, abs=1e-3)
    assert pushed.robot.end[0] == pytest.approx(0.56, abs=0.005)
    assert faulted.robot is None and "control loop stopped" in faulted.fault
    assert faulted.action.metres.point[:2] == pytest.approx([0.5, 0.0], abs=1e-3)
    assert load_session(engine.trial.folder).outcome.stop.code is StopCode.FAULT


def test_an_e_stopped_step_is_recorded_with_where_the_finger_stopped(franka_engine):
    engine, robot, panda, action = franka_engine
    panda.at_tick[1200] = robot.stop
    record = engine.execute(action)
    assert record.estopped and "e-stop" in record.robot.message
    assert record.robot.end == pytest.approx(panda.ball().tolist())
    assert 0.5 < record.robot.end[0] < 0.55  # mid-drag, not the planned 0.56
    assert load_session(engine.trial.folder).steps[-1].robot.end == record.robot.end
    with pytest.raises(TargetRefused, match="e-stop"):  # the robot refuses until the e-stop is released
        robot.check_push(Push.of((0.5, 0.0, REST_Z), (1.0, 0.0), 0.05))


# --- the e-stop when libfranka's stop() fails, and during the return home ------------------------
def test_the_drag_ends_at_the_next_tick_on_its_own_flag_when_libfrankas_stop_fails():
    """libfranka's stop() can raise (a lost command) and stop nothing; the control loop must still
    end at the next tick because it reads the e-stop flag itself."""
    robot, panda = connect(stop_fails=True)
    panda.at_tick[1500] = robot.stop
    report = robot.push(PUSH)
    assert ("robot.stop",) in panda.log and panda.running is False  # the stop was tried, and failed
    assert max(t.tick for t in panda.targets("set_control")) == 1500
    assert report.stopped and "e-stop" in report.message and robot.state() == "stopped (e-stop)"
    assert report.end == pytest.approx(tuple(panda.ball()))
    assert "move_to_joint_position" not in panda.names()


def test_an_e_stop_during_the_return_home_is_reported_and_its_error_does_not_fail_the_next_push():
    robot, panda = connect()
    panda.during_move["move_to_joint_position"] = robot.stop
    report = robot.push(PUSH)
    assert (
        report.stopped and report.message == "pushed; the e-stop stopped the return to the observation pose"
    )
    assert report.end[0] == pytest.approx(PUSH.end[0], abs=0.005)  # where the drag ended
    assert robot.estopped() and robot.state() == "stopped (e-stop)"
    robot.reset_stop()
    assert robot.push(PUSH).message == "pushed"


def test_an_e_stop_during_the_return_home_that_libfranka_cannot_stop_is_still_reported():
    robot, panda = connect(stop_fails=True)
    panda.during_move["move_to_joint_position"] = robot.stop
    report = robot.push(PUSH)
    assert report.stopped and "e-stop came during the return" in report.message
    assert robot.estopped()
    with pytest.raises(TargetRefused, match="e-stop"):
        robot.push(PUSH)


# --- frames: the flange, Desk's end effector, panda-py's hand tool point --------------------------
def flange_by_dh(q: np.ndarray) -> np.ndarray:
    """The flange pose from Franka's published (modified) Denavit–Hartenberg parameters."""
    rows = [(0, 0.333, 0), (0, 0, -np.pi / 2), (0, 0.316, np.pi / 2), (0.0825, 0, np.pi / 2)]
    rows += [(-0.0825, 0.384, -np.pi / 2), (0, 0, np.pi / 2), (0.088, 0, np.pi / 2), (0, 0.107, 0)]
    pose = np.eye(4)
    for (a, d, alpha), theta in zip(rows, [*q, 0.0], strict=True):
        ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
        pose = pose @ np.array(
            [[ct, -st, 0, a], [st * ca, ct * ca, -sa, -d * sa], [st * sa, ct * sa, ca, d * ca], [0, 0, 0, 1]]
        )
    return pose


def test_panda_pys_kinematics_are_the_franka_hands_tool_point_not_the_flange():
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = np.array(CONFIG.home_joints) + rng.uniform(-0.5, 0.5, 7)
        hand_in_flange = invert_pose(flange_by_dh(q)) @ panda_py.fk(q)
        assert hand_in_flange[:3, 3] == pytest.approx([0, 0, 0.1034], abs=5e-4)  # fk: 0.103 m
        assert hand_in_flange[:3, :3] == pytest.approx(F_T_HAND[:3, :3], abs=1e-9)


DESKS = {
    # Desk set to the Franka Hand, the finger held in the hand: O_T_EE is the hand's tool point.
    "hand": FrankaConfig(hostname="franka.lab", F_T_EE=FRANKA_HAND_F_T_EE, flange_to_ball=0.2634),
    # A printed finger on the bare flange, Desk set to no end effector: O_T_EE is the flange.
    "flange": FrankaConfig(hostname="franka.lab", F_T_EE=FLANGE_F_T_EE, flange_to_ball=0.16),
}


@pytest.mark.parametrize("desk", DESKS)
def test_the_ball_centre_lands_on_the_commanded_point_whatever_desks_end_effector(desk):
    config = DESKS[desk]
    robot, panda = connect(config)
    rest_z = config.table.finger_center_z
    push = Push.of((0.5, 0.05, rest_z), (1.0, 0.0), 0.08)
    plan = robot.plan_push(push)
    for q, target in zip(plan.joint_solutions, plan.targets, strict=True):  # the reach check's joints
        assert ball_at(q, config.flange_to_ball) == pytest.approx(target, abs=1e-3)
    in_contact = []
    panda.at_tick[800] = lambda: in_contact.append(panda.ball())  # mid-drag, where the ball really is
    report = robot.push(push)
    approach = panda.targets("move_to_pose")[0]
    assert approach.ball == pytest.approx(np.add(push.point, [0, 0, config.lift]), abs=1e-9)
    contact = np.array([t.ball for t in panda.targets() if t.ball[2] < rest_z - config.press_depth + 1e-4])
    assert contact[0] == pytest.approx([0.5, 0.05, rest_z - config.press_depth], abs=1e-3)
    assert contact[-1] == pytest.approx([0.58, 0.05, rest_z - config.press_depth], abs=1e-3)
    assert in_contact[0][1:] == pytest.approx([0.05, rest_z], abs=1e-6)  # on the cloth, on the line
    assert report.end == pytest.approx((0.58, 0.05, rest_z), abs=0.005) and report.message == "pushed"
    assert robot.finger_position() == pytest.approx(tuple(panda.ball()))  # read back through O_T_EE
    assert robot.base_T_tool()[:3, 3] == pytest.approx(panda.position)  # the flange, not Desk's EE


@pytest.mark.parametrize("configured,robot_desk", [("hand", "flange"), ("flange", "hand")])
def test_a_desk_end_effector_that_is_not_the_configs_is_refused_at_connect_in_one_line(
    configured, robot_desk
):
    config = DESKS[configured]
    factory, made = FakePanda.factory(F_T_EE=DESKS[robot_desk].F_T_EE)
    with pytest.raises(ConfigError, match="the robot's end-effector frame F_T_EE") as error:
        FrankaRobot(config, panda_factory=factory)
    message = str(error.value)
    assert "\n" not in message and "config's F_T_EE" in message
    assert ("Franka Hand" in message) and ("the flange" in message)  # both frames named
    assert made["panda"].log == [("connect", "franka.lab")]  # nothing set, nothing moved


def test_a_desk_frame_within_a_millimetre_is_accepted():
    nudged = list(FRANKA_HAND_F_T_EE)
    nudged[14] += 0.0008  # 0.8 mm along z: a measurement's rounding
    robot, _ = connect(CONFIG, F_T_EE=tuple(nudged))
    assert robot.state() == "idle"
    factory, _ = FakePanda.factory(F_T_EE=tuple(nudged[:14] + [nudged[14] + 0.0004, 1.0]))
    with pytest.raises(ConfigError, match="F_T_EE"):
        FrankaRobot(CONFIG, panda_factory=factory)


def test_an_old_config_with_finger_length_is_one_line_naming_the_new_keys(tmp_path):
    path = tmp_path / "franka.json"
    path.write_text('{"finger_length": 0.16}')
    with pytest.raises(ConfigError, match="finger_length is gone.*flange_to_ball.*F_T_EE"):
        FrankaConfig.load(path)


@pytest.mark.parametrize(
    "values,message",
    [((1.0,) * 16, "is not a rigid transform"), ((0.0,) * 15, "needs 16 finite numbers")],
)
def test_a_desk_frame_that_is_not_a_rigid_transform_is_refused(values, message):
    with pytest.raises(ConfigError, match=f"F_T_EE {message}"):
        FrankaConfig(F_T_EE=values)


def test_a_mismatched_desk_frame_stops_the_rig_instead_of_falling_back_to_the_sim(monkeypatch, tmp_path):
    """The fallback to the simulated world is for absent hardware; a robot whose end effector is
    not the config's is present and wrong, and must stop the start with its one line."""
    calibration = save_calibration(
        tmp_path / "calibration.json", INTRINSICS, HandEyeResult(TRUE_TOOL_T_CAM, "park", 12, 0.3, 0.05, 30.0)
    )
    made = {}
    monkeypatch.setattr(
        robot.franka,
        "connect_panda",
        lambda host, timeout_s, progress: made.setdefault("panda", FakePanda(host, F_T_EE=FLANGE_F_T_EE)),
    )
    notices = []
    with pytest.raises(ConfigError, match="the robot's end-effector frame F_T_EE"):
        open_rig(
            RigRequest("franka", "realsense", "franka.lab", calibration=str(calibration)), notices.append
        )
    assert notices == [] and not made["panda"].commands
