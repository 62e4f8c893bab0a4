"""The Franka backend: planning with the real panda-py kinematics, and the command sequence it
sends checked against a recording stand-in for the `panda_py.Panda` object (the only stand-in)."""

import json
import time

import numpy as np
import panda_py
import pytest
from panda_py import controllers

from robot.franka import FrankaConfig, FrankaRobot
from robot.workspace import tool_down
from robot.protocols import DeviceUnavailable, RobotFault, TargetRefused


class RecordingRobot:
    def __init__(self, log):
        self.log = log

    def set_collision_behavior(self, *thresholds):
        self.log.append(("set_collision_behavior", thresholds))

    def stop(self):
        self.log.append(("robot.stop",))


class RecordingContext:
    def __init__(self, log, frequency, max_runtime, fail_after=None):
        self.log, self.frequency, self.max_runtime, self.fail_after = log, frequency, max_runtime, fail_after
        self.num_ticks, self.time = 0, 0.0

    def ok(self):
        if self.fail_after is not None and self.num_ticks >= self.fail_after:
            raise RuntimeError("libfranka: Move command aborted: motion aborted by reflex! [cartesian_reflex]")
        self.num_ticks += 1
        self.time = self.num_ticks / self.frequency
        return self.time <= self.max_runtime


class RecordingPanda:
    """Stands in for panda_py.Panda only: records every call, answers like a healthy robot."""

    def __init__(self, hostname, move_ok=True, fail_after=None):
        self.hostname, self.move_ok, self.fail_after = hostname, move_ok, fail_after
        self.log = [("connect", hostname)]
        self.position = np.array([0.5, 0.0, 0.4])

    def get_robot(self):
        return RecordingRobot(self.log)

    def move_to_pose(self, positions, orientations, speed_factor):
        self.log.append(("move_to_pose", np.array(positions), np.array(orientations), speed_factor))
        self.position = np.array(positions[-1])
        return self.move_ok

    def move_to_joint_position(self, waypoints, speed_factor):
        self.log.append(("move_to_joint_position", np.array(waypoints), speed_factor))
        return True

    def start_controller(self, controller):
        self.log.append(("start_controller", controller))

    def create_context(self, frequency, max_runtime):
        self.log.append(("create_context", frequency, max_runtime))
        return RecordingContext(self.log, frequency, max_runtime, self.fail_after)

    def stop_controller(self):
        self.log.append(("stop_controller",))

    def get_position(self):
        return self.position

    def get_pose(self):
        pose = np.eye(4)
        pose[:3, :3] = np.diag([1.0, -1.0, -1.0])  # tool pointing down
        pose[:3, 3] = self.position
        return pose

    def raise_error(self):
        self.log.append(("raise_error",))
        raise RuntimeError("libfranka: Motion finished commanded, but the robot is still moving!")

    def recover(self):
        self.log.append(("recover",))


CONFIG = FrankaConfig(hostname="franka.lab")
POINT = np.array([0.5, 0.05, CONFIG.table_z + CONFIG.cloth_thickness + CONFIG.finger_radius])
DIRECTION = np.array([1.0, 0.0])


def connect(**kwargs):
    holder = {}

    def factory(hostname):
        holder["panda"] = RecordingPanda(hostname, **kwargs)
        return holder["panda"]

    return FrankaRobot(CONFIG, panda_factory=factory), holder["panda"]


def names(log):
    return [entry[0] for entry in log]


def test_connect_sets_collision_thresholds_explicitly_on_a_recording_stand_in_for_panda():
    _, panda = connect()
    assert panda.log[0] == ("connect", "franka.lab")
    name, thresholds = panda.log[1]
    assert name == "set_collision_behavior"
    assert list(thresholds[0]) == list(CONFIG.torque_thresholds) and list(thresholds[2]) == list(CONFIG.force_thresholds)


def test_push_command_sequence_on_a_recording_stand_in_for_panda():
    robot, panda = connect()
    report = robot.push(POINT, DIRECTION, 0.08)
    sequence = [n for n in names(panda.log) if n != "set_collision_behavior"]
    assert sequence == ["connect", "move_to_pose", "start_controller", "create_context", "stop_controller",
                        "move_to_joint_position"]
    _, positions, orientations, speed = next(e for e in panda.log if e[0] == "move_to_pose")
    assert positions[0] == pytest.approx(POINT + [0, 0, CONFIG.lift + CONFIG.finger_length])
    assert orientations[0] == pytest.approx([1.0, 0.0, 0.0, 0.0])  # scalar-last quaternion, tool down, yaw 0
    assert speed == CONFIG.move_speed_factor
    controller = next(e[1] for e in panda.log if e[0] == "start_controller")
    assert isinstance(controller, controllers.CartesianImpedance)
    frequency, runtime = next(e[1:] for e in panda.log if e[0] == "create_context")
    assert frequency == CONFIG.control_frequency and runtime > 0.5
    home = next(e[1] for e in panda.log if e[0] == "move_to_joint_position")
    assert home[0] == pytest.approx(CONFIG.home_joints)
    assert report.start == pytest.approx(tuple(POINT)) and report.end == pytest.approx(tuple(POINT + [0.08, 0, 0]))
    assert report.message == "pushed" and robot.state() == "idle"


def test_the_plan_uses_the_real_panda_kinematics():
    robot, _ = connect()
    plan = robot.plan_push(POINT, DIRECTION, 0.08)
    assert len(plan.joint_solutions) == 4
    for q, waypoint in zip(plan.joint_solutions, plan.waypoints):
        flange = panda_py.fk(q)
        assert flange[:3, 3] == pytest.approx(waypoint + [0, 0, CONFIG.finger_length], abs=1e-3)
        assert flange[:3, 2] == pytest.approx([0, 0, -1], abs=1e-6)  # tool z points down
    pressed = plan.contact_path[1][2] - (plan.waypoints[1][2] + CONFIG.finger_length)
    assert pressed == pytest.approx(-CONFIG.press_depth)


def test_a_push_near_the_base_turns_the_wrist_instead_of_being_refused():
    near_base = np.array([0.27, 0.05, POINT[2]])
    along_y = np.array([0.0, 1.0])
    fixed_yaw = FrankaRobot(CONFIG, panda_factory=RecordingPanda)
    fixed_yaw.reach.yaws = (0.0,)
    with pytest.raises(TargetRefused, match="out of the Panda's reach"):
        fixed_yaw.plan_push(near_base, along_y, 0.05)
    robot, panda = connect()
    plan = robot.plan_push(near_base, along_y, 0.05)
    rotation = panda_py.fk(plan.joint_solutions[0])[:3, :3]
    assert rotation[:, 2] == pytest.approx([0, 0, -1], abs=1e-6)
    assert np.degrees(np.arctan2(rotation[1, 0], rotation[0, 0])) == pytest.approx(45.0, abs=1e-3)
    for q, waypoint in zip(plan.joint_solutions, plan.waypoints):
        assert panda_py.fk(q)[:3, :3] == pytest.approx(rotation, abs=1e-6)  # one yaw for the whole push
        assert panda_py.fk(q)[:3, 3] == pytest.approx(waypoint + [0, 0, CONFIG.finger_length], abs=1e-3)
    robot.push(near_base, along_y, 0.05)
    _, _, orientations, _ = next(e for e in panda.log if e[0] == "move_to_pose")
    assert orientations[0] == pytest.approx(plan.orientation_xyzw)
    assert plan.orientation_xyzw == pytest.approx([np.cos(np.pi / 8), np.sin(np.pi / 8), 0.0, 0.0])


@pytest.mark.parametrize(
    "point,distance,message",
    [((0.95, 0.0, 0.025), 0.05, "outside the workspace"), ((0.5, 0.0, 0.025), 0.6, "outside the workspace"),
     ((0.78, 0.34, 0.025), 0.01, "reach")],
)
def test_refused_targets_send_nothing_to_the_recording_stand_in_for_panda(point, distance, message):
    robot, panda = connect()
    before = list(panda.log)
    with pytest.raises(TargetRefused, match=message):
        robot.push(np.array(point), DIRECTION, distance)
    assert panda.log == before


def test_a_failed_move_calls_raise_error_and_becomes_a_fault_on_a_recording_stand_in_for_panda():
    robot, panda = connect(move_ok=False)
    with pytest.raises(RobotFault, match="moving above the operation point failed: libfranka"):
        robot.push(POINT, DIRECTION, 0.08)
    assert "raise_error" in names(panda.log) and "start_controller" not in names(panda.log)
    assert robot.state().startswith("fault")
    robot.reset_stop()
    assert names(panda.log)[-1] == "recover" and robot.state() == "idle"


def test_a_control_loop_error_surfaces_and_the_controller_stops_on_a_recording_stand_in_for_panda():
    robot, panda = connect(fail_after=100)
    with pytest.raises(RobotFault, match="control loop stopped: libfranka: Move command aborted"):
        robot.push(POINT, DIRECTION, 0.08)
    assert names(panda.log)[-1] == "stop_controller"


def test_e_stop_stops_motion_and_refuses_pushes_on_a_recording_stand_in_for_panda():
    robot, panda = connect()
    robot.stop()
    assert names(panda.log)[-1] == "robot.stop"
    with pytest.raises(TargetRefused, match="e-stop"):
        robot.push(POINT, DIRECTION, 0.08)
    robot.reset_stop()
    robot.push(POINT, DIRECTION, 0.08)


def test_connecting_to_an_absent_robot_is_one_clear_error():
    began = time.monotonic()
    with pytest.raises(DeviceUnavailable, match="no Franka reachable at 127.0.0.1 .*FCI"):
        FrankaRobot(FrankaConfig(hostname="127.0.0.1"))
    assert time.monotonic() - began < 5


def test_the_config_file_round_trips_and_rejects_unknown_keys(tmp_path):
    path = tmp_path / "franka.json"
    path.write_text(json.dumps({**CONFIG.to_dict(), "hostname": "10.0.0.2"}))
    loaded = FrankaConfig.load(path)
    assert loaded.hostname == "10.0.0.2" and loaded.home_joints == CONFIG.home_joints
    path.write_text(json.dumps({"hostnmae": "x"}))
    with pytest.raises(ValueError, match="unknown Franka config keys"):
        FrankaConfig.load(path)
