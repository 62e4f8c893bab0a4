"""The one push guard (workspace box, table plane, reach), shortening a push to what it allows,
and the property that no pose outside the workspace or below the table is ever commanded — on
the simulated robot and on the Franka backend over its faithful panda-py stand-in."""

import numpy as np
import pytest
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st

from app.actions import ActionError, PixelAction, to_world
from robot.franka import FrankaConfig, FrankaRobot
from robot.geometry import CameraIntrinsics, TableGeometry, look_down_pose
from robot.protocols import Frame, Push, TargetRefused
from robot.workspace import MAX_PRESS_DEPTH, PandaReach, PushGuard, Workspace, longest_allowed_push

from .fakes import FakePanda

BOX = Workspace(lower=(0.25, -0.35, 0.0), upper=(0.80, 0.35, 0.45))
TABLE = TableGeometry()
REST_Z = TABLE.finger_center_z
CAMERA = Frame(
    np.zeros((480, 640, 3), np.uint8),
    CameraIntrinsics.from_fovy(640, 480, 55.0),
    look_down_pose((0.5, 0.0, 0.75)),
    0.0,
)


def box_check(push):
    BOX.check(push.waypoints(lift=0.05), "push waypoint")


def test_a_push_is_one_normalised_type_with_its_end_and_waypoints():
    push = Push.of((0.5, 0.0, REST_Z), (3.0, 4.0), 0.1)
    assert push.direction == pytest.approx((0.6, 0.8)) and push.end == pytest.approx((0.56, 0.08, REST_Z))
    assert push.waypoints(0.05)[[0, 3], 2] == pytest.approx([REST_Z + 0.05] * 2)
    shorter = push.shortened(0.05)
    assert shorter.distance == 0.05 and shorter.requested_distance == 0.1 and shorter.point == push.point
    for point, direction, distance, message in [
        ((0.5, 0, REST_Z), (0, 0), 0.1, "direction is zero"),
        ((0.5, 0, REST_Z), (1, 0), -0.1, "positive"),
        ((0.5, np.nan, REST_Z), (1, 0), 0.1, "finite"),
    ]:
        with pytest.raises(TargetRefused, match=message):
            Push.of(point, direction, distance)
    with pytest.raises(TargetRefused, match="longer"):
        Push((0.5, 0.0, REST_Z), (1.0, 0.0), 0.2, 0.1)


def test_the_guard_checks_the_pressed_path_against_the_table_and_the_box():
    guard = PushGuard(BOX, TABLE, PandaReach(), lift=0.05, press_depth=0.01)
    push = Push.of((0.5, 0.0, REST_Z), (1.0, 0.0), 0.08)
    targets = guard.targets(push)
    assert targets[1:3, 2] == pytest.approx([REST_Z - 0.01] * 2) and targets[[0, 3], 2] == pytest.approx(
        [REST_Z + 0.05] * 2
    )
    guard.check(push)
    with pytest.raises(TargetRefused, match="below the table"):
        guard.check(Push.of((0.5, 0.0, REST_Z - MAX_PRESS_DEPTH), (1.0, 0.0), 0.08))
    low_box = Workspace(lower=(0.25, -0.35, REST_Z - 0.005), upper=(0.80, 0.35, 0.45))
    with pytest.raises(TargetRefused, match="outside the workspace"):  # only the pressed path leaves the box
        PushGuard(low_box, TABLE, PandaReach(), lift=0.05, press_depth=0.01).check(push)


def test_an_allowed_push_keeps_its_distance():
    push = Push.of((0.5, 0.0, 0.02), (1.0, 0.0), 0.087)
    assert longest_allowed_push(box_check, push) is push


def test_a_push_leaving_the_box_stops_at_its_wall():
    push = longest_allowed_push(box_check, Push.of((0.30, 0.0, 0.02), (-1.0, 0.0), 0.087))
    assert 0.05 - 0.002 <= push.distance <= 0.05 and push.requested_distance == 0.087


@pytest.mark.parametrize("start_x,min_fraction", [(0.20, 0.5), (0.27, 0.5), (0.30, 1.0)])
def test_the_first_refusal_is_raised_when_too_little_is_left(start_x, min_fraction):
    with pytest.raises(TargetRefused, match="outside the workspace"):
        longest_allowed_push(box_check, Push.of((start_x, 0.0, 0.02), (-1.0, 0.0), 0.087), min_fraction)


@given(
    x=st.floats(0.26, 0.79),
    y=st.floats(-0.34, 0.34),
    angle=st.floats(0, 2 * np.pi),
    distance=st.floats(0.01, 0.3),
)
def test_whatever_is_returned_passes_the_check_and_is_not_needlessly_short(x, y, angle, distance):
    push = Push.of((x, y, 0.02), (np.cos(angle), np.sin(angle)), distance)
    try:
        allowed = longest_allowed_push(box_check, push)
    except TargetRefused:
        with pytest.raises(TargetRefused):
            box_check(push.shortened(distance / 2))
        return
    box_check(allowed)
    assert allowed.distance <= distance
    if allowed.distance < distance:
        with pytest.raises(TargetRefused):
            box_check(push.shortened(allowed.distance + 0.002 + 1e-9))


# --- the property: nothing outside the workspace or below the table is ever commanded ------------
# Mostly clicks on the middle of the image (most of them then push), some anywhere (most are refused).
clicks = st.one_of(
    st.tuples(st.floats(200, 440), st.floats(150, 330)), st.tuples(st.floats(0, 639), st.floats(0, 479))
)
angles = st.floats(0, 2 * np.pi)
stretches = st.floats(5.0, 150.0)  # px: 0.8–24 cm on the table (the default stretch is 8.7 cm)
# The box's floor reaches above the pressed contact path (finger centre 0.003–0.023 m) in many draws.
boxes = st.tuples(st.floats(0.22, 0.35), st.floats(0.62, 0.80), st.floats(0.2, 0.35), st.floats(0.0, 0.02))


def pixel_action(click, angle, stretch):
    end = (click[0] + stretch * np.cos(angle), click[1] + stretch * np.sin(angle))
    return PixelAction(click, end, "property")


def inside(points, box: Workspace, floor_z: float) -> bool:
    points = np.atleast_2d(points)
    return bool(
        np.all(points >= np.array(box.lower) - 1e-9)
        and np.all(points <= np.array(box.upper) + 1e-9)
        and np.all(points[:, 2] >= floor_z - 1e-9)
    )


@settings(max_examples=40, deadline=None)
@example(  # the box floor between the pressed contact path (0.008 m) and the resting finger (0.023 m)
    click=(320.0, 240.0),
    angle=0.0,
    stretch=40.0,
    box=(0.25, 0.8, 0.35, 0.012),
    press_depth=0.015,
    lift=0.05,
    drag_speed=0.1,
    min_fraction=0.5,
)
@given(
    click=clicks,
    angle=angles,
    stretch=stretches,
    box=boxes,
    press_depth=st.floats(0.0, MAX_PRESS_DEPTH),
    lift=st.floats(0.01, 0.2),
    drag_speed=st.floats(0.02, 0.2),
    min_fraction=st.floats(0.2, 1.0),
)
def test_the_franka_never_commands_a_pose_outside_the_workspace_or_below_the_table(
    click, angle, stretch, box, press_depth, lift, drag_speed, min_fraction
):
    x_low, x_high, y_half, z_low = box
    config = FrankaConfig(
        hostname="franka.lab",
        workspace_lower=(x_low, -y_half, z_low),
        workspace_upper=(x_high, y_half, 0.45),
        press_depth=press_depth,
        lift=lift,
        drag_speed_factor=drag_speed,
    )
    factory, made = FakePanda.factory(floor_z=config.table.finger_center_z)
    robot = FrankaRobot(
        config,
        panda_factory=factory,
        impedance_controller=lambda **kwargs: made["panda"].impedance_controller(**kwargs),
    )
    panda = made["panda"]
    try:
        push = longest_allowed_push(
            robot.check_push,
            to_world(pixel_action(click, angle, stretch), CAMERA, config.table),
            min_fraction,
        )
    except (ActionError, TargetRefused) as error:
        event(f"refused ({type(error).__name__})")
        assert not panda.commands  # refused: nothing was sent
        return
    robot.push(push)
    event("pushed" if push.distance == push.requested_distance else "pushed, shortened")
    commanded = [
        c for c in panda.commands if c.kind != "move_to_joint_position"
    ]  # the home pose is joint space
    assert len(panda.targets("set_control")) > 100 and len(panda.targets("move_to_pose")) == 1
    fingers = np.array([c.ball for c in commanded])
    assert inside(fingers, config.workspace, robot.guard.floor_z)
    assert fingers[:, 2].min() == pytest.approx(config.table.finger_center_z - press_depth, abs=1e-6)


@pytest.fixture(scope="module")
def sim_world():
    from robot.sim import SimWorld
    from robot.sim.camera import SimCamera

    world = SimWorld()
    camera = SimCamera(world)
    frame = camera.read()
    camera.close()
    return world, frame


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    click=st.one_of(
        st.tuples(st.floats(240, 480), st.floats(240, 480)), st.tuples(st.floats(0, 719), st.floats(0, 719))
    ),
    angle=angles,
    stretch=stretches,
    box=boxes,
)
def test_the_sim_never_commands_a_pose_outside_the_workspace_or_below_the_table(
    sim_world, click, angle, stretch, box
):
    """The commanded drags are recorded before any physics runs (the sim is slow), from the clicks
    on a real SimCamera frame through to_world and the shortening to SimRobot.push."""
    from robot.sim.robot import LIFT, SimRobot

    world, frame = sim_world
    x_low, x_high, y_half, z_low = box
    workspace = Workspace((x_low, -y_half, z_low), (x_high, y_half, 0.45))
    robot = SimRobot(world, workspace=workspace)
    drags = []
    original = world.press_drag_lift
    world.press_drag_lift = lambda start, end, speed: drags.append((start, end)) or [(*end, REST_Z)]
    world.settle, settle = (lambda seconds: 0.0), world.settle
    try:
        push = longest_allowed_push(
            robot.check_push, to_world(pixel_action(click, angle, stretch), frame, world.config.table)
        )
        robot.push(push)
    except (ActionError, TargetRefused) as error:
        event(f"refused ({type(error).__name__})")
        assert not drags
        return
    finally:
        world.press_drag_lift, world.settle = original, settle
    event("pushed" if push.distance == push.requested_distance else "pushed, shortened")
    ((start, end),) = drags
    z = world.config.table.finger_center_z
    poses = np.array([[*start, z], [*end, z], [*start, z + LIFT], [*end, z + LIFT]])
    assert inside(poses, workspace, robot.guard.floor_z)


def test_an_e_stop_between_the_sim_check_and_the_motion_moves_nothing(sim_world, monkeypatch):
    from robot.sim.robot import SimRobot

    world, _ = sim_world
    robot = SimRobot(world)
    check_push = robot.check_push

    def check_then_e_stop(push):
        check_push(push)
        robot.stop()  # the operator's e-stop lands right after the check passed

    monkeypatch.setattr(robot, "check_push", check_then_e_stop)
    before = world.get_state()
    try:
        report = robot.push(Push.of((0.5, 0.0, world.config.table.finger_center_z), (1.0, 0.0), 0.05))
    finally:
        robot.reset_stop()
    assert report.stopped and np.array_equal(world.get_state(), before)
