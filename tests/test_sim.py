"""The simulated world: determinism, cloth behaviour, refusals, camera geometry, the hard fold."""

import subprocess
import sys

import mujoco
import numpy as np
import pytest

from perception import analyze
from robot.geometry import pixels_to_plane, project_points
from robot.protocols import Camera, Push, Robot, TargetRefused
from robot.sim import SimWorld, mesh
from robot.sim.camera import SimCamera
from robot.sim.oracle import MeshOracle
from robot.sim.robot import SimRobot
from robot.sim.tasks import cache_path, load_task

from .sim_estop import EStopAt

EASY, HARD = ("easy", 5), ("hard", 5)  # the states every test here shares (built once per run)


@pytest.fixture(scope="module")
def sim():
    world = SimWorld()
    camera = SimCamera(world)
    yield world, camera, SimRobot(world)
    camera.close()


@pytest.fixture(scope="module")
def easy_state(sim):
    world = sim[0]
    load_task(world, *EASY)
    return world.get_state()


def coverage(camera: SimCamera) -> float:
    return analyze(camera.read().image).coverage


def test_the_sim_is_a_camera_and_a_robot(sim):
    world, camera, robot = sim
    assert isinstance(camera, Camera)
    assert isinstance(robot, Robot)
    frame = camera.read()
    assert frame.image.shape == (720, 720, 3) and frame.image.dtype == np.uint8


def test_the_same_state_renders_the_same_image_bit_for_bit(sim, easy_state):
    world, camera, _ = sim
    load_task(world, *EASY)
    first = camera.read().image
    load_task(world, *HARD)
    other = camera.read().image
    load_task(world, *EASY)
    assert np.array_equal(camera.read().image, first)
    assert not np.array_equal(other, first)


def test_a_cached_task_restores_the_built_state(sim, easy_state):
    world, camera, _ = sim
    assert cache_path(world, *EASY).is_file()
    world.reset_flat()
    assert load_task(world, *EASY) is True
    assert np.array_equal(world.get_state(), easy_state)


def test_a_broken_cache_file_is_rebuilt_not_loaded(sim):
    world, _, _ = sim
    load_task(world, "flat", 0)
    built = world.get_state()
    path = cache_path(world, "flat", 0)
    for broken in (np.full_like(built, np.nan), built[:-5]):
        np.save(path, broken)
        world.teleport_finger((0.5, 0.0, 0.2))
        assert load_task(world, "flat", 0) is False
        assert np.array_equal(world.cloth_vertices(), SimWorld().cloth_vertices())
        assert np.array_equal(np.load(path), world.get_state())


def test_the_flat_reference_covers_the_whole_cloth(sim):
    world, camera, _ = sim
    load_task(world, "flat", 0)
    intrinsics = camera.intrinsics
    metres_per_pixel = world.config.camera_height / intrinsics.fx
    expected = (world.config.cloth_size / metres_per_pixel) ** 2 / (720 * 720)
    assert coverage(camera) == pytest.approx(expected, rel=0.03)


def test_a_drag_toward_the_flat_shape_raises_coverage_and_an_inward_drag_buckles_flat_cloth(sim, easy_state):
    """Pushing is not free ironing: a drag that pulls a crumpled cloth toward its flat shape (the
    mesh oracle's, which knows the mesh) raises the camera's coverage, while the same kind of drag
    run toward the middle of a flat cloth buckles it (the cloth under the finger goes with it, the
    cloth ahead buckles and stays buckled)."""
    world, camera, robot = sim
    world.set_state(easy_state)
    before = coverage(camera)
    start, end = MeshOracle(world.config, candidates=2).plan(world)
    world.press_drag_lift(start, end)
    world.simulate(0.2)
    assert coverage(camera) > before + 0.003
    world.reset_flat()
    flat = coverage(camera)
    robot.push(Push.of((0.40, 0.0, world.config.table.finger_center_z), (1.0, 0.0), 0.088))
    assert coverage(camera) < flat - 0.02
    assert world.cloth_vertices()[:, 2].max() > 0.012


@pytest.mark.parametrize("task", ["easy", "hard"])
def test_creases_persist_instead_of_springing_flat(sim, task):
    """5 s more settling changes rC by < 0.005 (issue 13). Stiffer contacts (-4e5) held the press
    better but chattered, and the hard fold crept open by 0.03 in 7.5 s."""
    world, camera, _ = sim
    load_task(world, task, EASY[1])
    flat = mesh.top_coverage(
        SimWorld().cloth_vertices(), mesh.triangles(world.model), world.config.cloth_center
    )
    triangles, center = mesh.triangles(world.model), world.config.cloth_center
    crumpled = mesh.top_coverage(world.cloth_vertices(), triangles, center) / flat
    heights = world.cloth_vertices()[:, 2]
    world.simulate(5.0)
    assert mesh.top_coverage(world.cloth_vertices(), triangles, center) / flat == pytest.approx(
        crumpled, abs=0.005
    )
    assert world.cloth_vertices()[:, 2].max() > 0.8 * heights.max()


def test_twenty_random_actions_keep_the_cloth_whole_and_the_finger_on_the_table(sim, easy_state):
    world, camera, robot = sim
    world.set_state(easy_state)
    rng = np.random.default_rng(0)
    done = 0
    triangles, edges = mesh.triangles(world.model), mesh.edges(world.model)
    for _ in range(20):
        vertices = world.cloth_vertices()
        point = vertices[rng.integers(len(vertices))].copy()
        point[2] = world.config.table.finger_center_z
        angle = rng.uniform(0, 2 * np.pi)
        try:
            report = robot.push(
                Push.of(point, (np.cos(angle), np.sin(angle)), float(rng.uniform(0.03, 0.12)))
            )
        except TargetRefused:
            continue
        done += 1
        assert report.duration_s > 0 and not report.stopped
        vertices = world.cloth_vertices()
        assert np.all(np.isfinite(vertices))
        assert vertices[:, 2].min() > -0.01 and vertices[:, 2].max() < 0.3
        assert np.all(np.abs(vertices[:, :2] - world.config.cloth_center) < 0.6)
        assert world.last_lowest_z > world.config.finger_radius - 0.002, "the finger sank into the table"
    assert done >= 10
    assert mesh.pierced_triangles(world.cloth_vertices(), triangles, edges) == 0


@pytest.mark.parametrize(
    "point,direction,distance,message",
    [
        ((0.95, 0.0, 0.023), (1.0, 0.0), 0.05, "outside the workspace"),
        ((0.5, 0.0, 0.023), (0.0, 1.0), 0.5, "outside the workspace"),
        ((0.74, 0.33, 0.023), (1.0, 0.0), 0.05, "out of the Panda's reach"),
        ((0.5, 0.0, 0.023), (0.0, 0.0), 0.05, "direction is zero"),
        ((0.5, 0.0, 0.023), (1.0, 0.0), -0.05, "positive"),
    ],
)
def test_refused_targets_move_nothing(sim, easy_state, point, direction, distance, message):
    world, _, robot = sim
    world.set_state(easy_state)
    before = world.get_state()
    with pytest.raises(TargetRefused, match=message):
        robot.push(Push.of(point, direction, distance))
    assert np.array_equal(world.get_state(), before)


def test_e_stop_ends_the_drag_within_one_physics_step_then_lifts(sim, easy_state):
    """A long drag across the cloth's middle (in the reach for every task state), e-stopped 3 cm in
    at a known physics step."""
    world, camera, robot = sim
    world.set_state(easy_state)
    push = Push.of((0.40, 0.0, world.config.table.finger_center_z), (1.0, 0.0), 0.15)
    direction = np.asarray(push.direction[:2], float)
    began = float(world.data.time)
    try:
        with EStopAt(world, robot, push.point[:2], direction, 0.03) as e_stop:
            report = robot.push(push)
    finally:
        robot.reset_stop()
    assert e_stop.time is not None and e_stop.finger is not None
    dt = world.model.opt.timestep
    # The step the e-stop came in finishes; then only the lift (0.12 s) runs.
    assert report.sim_time_s == pytest.approx(e_stop.time + dt - began + 0.12, abs=dt / 2)
    assert report.stopped and report.message.startswith("stopped by the e-stop mid-drag at (")
    assert np.linalg.norm(np.subtract(report.end, e_stop.finger)) < robot.drag_speed * 2 * dt
    along = (np.asarray(report.end[:2]) - push.point[:2]) @ direction
    assert 0.03 <= along < 0.035  # where it stopped, not the planned 0.15 m
    assert f"({report.end[0]:.3f}, {report.end[1]:.3f}) m" in report.message


def test_an_e_stop_refuses_new_pushes_until_released(sim, easy_state):
    world, camera, robot = sim
    world.set_state(easy_state)
    push = Push.of((0.40, 0.0, world.config.table.finger_center_z), (1.0, 0.0), 0.05)
    robot.stop()
    try:
        assert "stopped" in robot.state()
        before = world.get_state()
        with pytest.raises(TargetRefused, match="e-stop"):
            robot.push(push)
        assert np.array_equal(world.get_state(), before)
    finally:
        robot.reset_stop()
    assert robot.state() == "idle"


def test_pixel_to_world_to_pixel_in_the_sim_camera(sim):
    world, camera, _ = sim
    renderer = mujoco.Renderer(world.model, 720, 720)
    renderer.enable_segmentation_rendering()
    ball = world.model.geom("ball").id
    try:
        for target in [(0.5, 0.0, 0.05), (0.62, 0.1, 0.05), (0.35, -0.2, 0.08), (0.7, 0.25, 0.02)]:
            world.teleport_finger(target)
            renderer.update_scene(world.data, camera="top")
            segmentation = renderer.render()
            rows, cols = np.nonzero(
                (segmentation[..., 0] == ball) & (segmentation[..., 1] == mujoco.mjtObj.mjOBJ_GEOM)
            )
            seen = np.array([cols.mean(), rows.mean()])
            projected = project_points(camera.intrinsics, camera.base_T_cam, np.array([target]))[0]
            assert np.linalg.norm(seen - projected) < 0.6
            back = pixels_to_plane(camera.intrinsics, camera.base_T_cam, projected[None], target[2])[0]
            assert back == pytest.approx(target, abs=1e-9)
    finally:
        renderer.close()
        world.teleport_finger(world.config.home)


def test_the_hard_task_has_a_corner_folded_over_the_cloth(sim, easy_state):
    world, camera, _ = sim
    load_task(world, *HARD)
    vertices = world.cloth_vertices()
    hard = coverage(camera)
    corners = vertices[list(world.config.corner_vertices), :2]
    middle = mesh.footprint_centre(vertices)
    assert np.min(np.linalg.norm(corners - middle, axis=1)) < 0.12, "no corner lies over the cloth"
    world.reset_flat()
    assert hard < 0.92 * coverage(camera), "a corner folded over hides about 1/8 of the cloth"


def test_missing_gl_names_the_debian_packages():
    code = (
        "from robot.sim import SimWorld\n"
        "from robot.sim.camera import SimCamera\n"
        "from robot.protocols import DeviceUnavailable\n"
        "try:\n"
        "    SimCamera(SimWorld()).read()\n"
        "except DeviceUnavailable as e:\n"
        "    print(e)\n"
    )
    env = {"MUJOCO_GL": "glx", "PATH": "/usr/bin:/bin"}
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60)
    assert "libegl1" in run.stdout and "MUJOCO_GL=egl" in run.stdout, run.stdout + run.stderr
