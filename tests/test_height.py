"""Wrinkle height from depth: the pure measure on planes and bumps of known height, and the sim's
depth render measured against the cloth mesh itself."""

import numpy as np
import pytest

from perception import analyze
from perception.errors import PerceptionError
from perception.height import height_map, measure_height
from robot.geometry import CameraIntrinsics, look_down_pose, make_pose, project_points
from robot.sim import SimWorld
from robot.sim.camera import SimCamera
from robot.sim.tasks import load_task

INTRINSICS = CameraIntrinsics.from_fovy(240, 200, 50.0)
FLAT_TOP = 0.006


def plane_depth(base_T_cam: np.ndarray, plane_z: float) -> np.ndarray:
    """Depth (z along the optical axis) of the plane z = plane_z seen by the camera."""
    rows, cols = np.mgrid[0 : INTRINSICS.height, 0 : INTRINSICS.width]
    rays = np.stack([(cols - INTRINSICS.cx) / INTRINSICS.fx, (rows - INTRINSICS.cy) / INTRINSICS.fy], -1)
    rays = np.concatenate([rays, np.ones(rays.shape[:2] + (1,))], -1) @ base_T_cam[:3, :3].T
    return ((plane_z - base_T_cam[2, 3]) / rays[..., 2]).astype(np.float32)


def tilted_pose() -> np.ndarray:
    """A camera 0.7 m up looking down, tilted 20° about its x axis (an arm-mounted D435)."""
    angle = np.radians(20)
    tilt = np.array([[1, 0, 0], [0, np.cos(angle), -np.sin(angle)], [0, np.sin(angle), np.cos(angle)]])
    down = look_down_pose((0.5, 0.0, 0.7))
    return make_pose(down[:3, :3] @ tilt, down[:3, 3])


@pytest.mark.parametrize("pose", [look_down_pose((0.5, 0.0, 0.75)), tilted_pose()], ids=["down", "tilted"])
def test_a_flat_cloth_measures_zero_and_a_raised_patch_its_height(pose):
    mask = np.zeros((INTRINSICS.height, INTRINSICS.width), bool)
    mask[40:160, 60:180] = True
    flat = measure_height(plane_depth(pose, FLAT_TOP), mask, INTRINSICS.K, pose, FLAT_TOP)
    assert flat.height_rms_mm == pytest.approx(0, abs=1e-3)
    assert flat.max_ridge_mm == pytest.approx(0, abs=1e-3)
    assert flat.valid_fraction == 1.0
    depth = plane_depth(pose, FLAT_TOP)
    depth[40:100, 60:120] = plane_depth(pose, FLAT_TOP + 0.010)[40:100, 60:120]  # a quarter 10 mm up
    raised = measure_height(depth, mask, INTRINSICS.K, pose, FLAT_TOP)
    assert raised.height_rms_mm == pytest.approx(np.sqrt(0.25 * 10**2), rel=1e-3)
    assert raised.max_ridge_mm == pytest.approx(10, rel=1e-3)


def test_missing_depth_is_left_out_and_one_speckle_does_not_set_the_ridge():
    pose = look_down_pose((0.5, 0.0, 0.75))
    mask = np.ones((INTRINSICS.height, INTRINSICS.width), bool)
    depth = plane_depth(pose, FLAT_TOP + 0.004)
    depth[:, : INTRINSICS.width // 2] = 0  # a D435 hole: no depth
    depth[150, 200] = plane_depth(pose, FLAT_TOP + 0.05)[150, 200]  # one speckle 5 cm up
    measure = measure_height(depth, mask, INTRINSICS.K, pose, FLAT_TOP)
    assert measure.valid_fraction == pytest.approx(0.5)
    assert measure.max_ridge_mm == pytest.approx(4, rel=1e-3)
    assert 4 < measure.height_rms_mm < 4.2
    assert np.isnan(height_map(depth, INTRINSICS.K, pose, FLAT_TOP)[:, 0]).all()
    nothing = measure_height(np.zeros_like(depth), mask, INTRINSICS.K, pose, FLAT_TOP)
    assert (nothing.height_rms_mm, nothing.valid_fraction) == (0.0, 0.0)


def test_a_depth_image_of_another_size_is_refused_in_one_line():
    pose = look_down_pose((0.5, 0.0, 0.75))
    with pytest.raises(PerceptionError, match="same size: align the depth"):
        measure_height(plane_depth(pose, FLAT_TOP), np.ones((10, 10), bool), INTRINSICS.K, pose, FLAT_TOP)


@pytest.fixture(scope="module")
def sim():
    world = SimWorld()
    camera = SimCamera(world)
    yield world, camera
    camera.close()


@pytest.mark.parametrize("task", ["flat", "easy"])
def test_the_sim_depth_height_matches_the_mesh(sim, task):
    """The rendered top surface is the flex's shell, a vertex radius above each vertex: where a
    vertex projects, the depth's height is that vertex's top (median within 0.5 mm; slopes and
    vertices hidden under a ridge differ more), and the RMS and highest ridge agree with the
    vertices' (which sample compressed cloth more densely than pixels do, hence 15 %)."""
    world, camera = sim
    load_task(world, task, 5)  # the seed tests/test_sim.py shares
    frame = camera.read()
    assert frame.depth_m is not None and frame.depth_m.shape == frame.image.shape[:2]
    top = world.config.table.cloth_top_z
    mask = analyze(frame.image).mask
    measure = measure_height(frame.depth_m, mask, frame.intrinsics.K, frame.base_T_cam, top)
    vertices = world.cloth_vertices() + [0.0, 0.0, world.config.vertex_radius]
    pixels = np.round(project_points(frame.intrinsics, frame.base_T_cam, vertices)).astype(int)
    seen = height_map(frame.depth_m, frame.intrinsics.K, frame.base_T_cam, top)[pixels[:, 1], pixels[:, 0]]
    vertex_heights = np.clip(vertices[:, 2] - top, 0, None)
    assert np.median(np.abs(seen - (vertices[:, 2] - top))) < 0.0005
    if task == "flat":
        assert measure.height_rms_mm < 0.3 and measure.max_ridge_mm < 0.5
        return
    assert measure.height_rms_mm > 3, "a crumpled cloth stands well above its flat thickness"
    assert measure.height_rms_mm == pytest.approx(np.sqrt(np.mean(vertex_heights**2)) * 1e3, rel=0.15)
    assert measure.max_ridge_mm == pytest.approx(vertex_heights.max() * 1e3, abs=3)
