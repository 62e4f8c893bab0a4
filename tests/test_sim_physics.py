"""Mesh-level physics of the simulated cloth: no self-intersection, tasks as the thesis defines
them (easy: no fold-overs; hard: a corner folded flat over), a finger that presses on the cloth
and drags it, and builds the e-stop cannot cut short."""

import numpy as np
import pytest

from robot.sim import SimWorld, mesh
from robot.sim.tasks import cache_path, load_task

SEED = 5  # the seed tests/test_sim.py builds too: the session cache shares the states


@pytest.fixture(scope="module")
def world():
    return SimWorld()


@pytest.fixture(scope="module")
def geometry(world):
    rest = world.config.rest_positions()
    return rest, mesh.triangles(world.model), mesh.edges(world.model)


def test_a_folded_mesh_is_seen_as_pierced_and_flipped(world, geometry):
    """The metrics themselves: a flat sheet is clean; one half mirrored over the other is half
    flipped and clean; pushing a band of the top layer down through the bottom one pierces it."""
    rest, triangles, edges = geometry
    assert mesh.pierced_triangles(rest, triangles, edges) == 0
    assert mesh.flipped_fraction(rest, rest, triangles) == 0
    center = world.config.cloth_center[0]
    folded = rest.copy()
    right = folded[:, 0] > center + 1e-6
    folded[right, 0] = 2 * center - folded[right, 0]
    folded[right, 2] += 0.006
    assert mesh.flipped_fraction(folded, rest, triangles) == pytest.approx(0.5, abs=0.05)
    assert mesh.pierced_triangles(folded, triangles, edges) == 0
    band = right & (np.abs(folded[:, 0] - (center - 0.08)) < 0.02)
    folded[band, 2] = rest[band, 2] - 0.004
    assert mesh.pierced_triangles(folded, triangles, edges) > 10


@pytest.mark.parametrize("task,flipped", [("easy", (0.0, 0.02)), ("hard", (0.05, 1.0))])
def test_built_tasks_do_not_pierce_and_fold_over_as_defined(world, geometry, task, flipped):
    rest, triangles, edges = geometry
    load_task(world, task, SEED)
    vertices = world.cloth_vertices()
    assert mesh.pierced_triangles(vertices, triangles, edges) == 0
    assert flipped[0] <= mesh.flipped_fraction(vertices, rest, triangles) <= flipped[1]
    assert np.linalg.norm(mesh.footprint_centre(vertices) - world.config.cloth_center) < 0.005


def test_a_build_with_the_e_stop_engaged_is_whole_cached_and_the_same_bit_for_bit(world):
    """An e-stop pressed while a task builds must not leave a half-crumpled state in the cache."""
    load_task(world, "easy", SEED)
    expected = world.get_state()
    path = cache_path(world, "easy", SEED)
    path.unlink()
    world.stop_requested.set()
    try:
        assert load_task(world, "easy", SEED) is False
    finally:
        world.stop_requested.clear()
    assert np.array_equal(np.load(path), expected)
    assert np.array_equal(world.get_state(), expected)
    assert not np.allclose(world.cloth_vertices(), SimWorld().cloth_vertices(), atol=0.01)


def flap_heights(vertices: np.ndarray, rest: np.ndarray, triangles: np.ndarray, corners) -> np.ndarray:
    """Heights (m) of the vertices of upside-down triangles of the folded flap: those whose flat
    positions lie inside a corner's fold (the crease of a corner laid on the middle runs 0.18–0.22 m
    from it in |dx| + |dy|), not those of a crumpling ridge that leans over elsewhere."""
    flipped = np.sign(mesh.signed_areas(vertices, triangles)) != np.sign(mesh.signed_areas(rest, triangles))
    corner_distance = np.abs(rest[:, None, :2] - rest[list(corners), None, :2].transpose(1, 0, 2)).sum(-1)
    in_flap = corner_distance.min(axis=1) < 0.17
    flap = flipped & in_flap[triangles].all(axis=1)
    return vertices[np.unique(triangles[flap]), 2]


def test_the_hard_flap_lies_flat_on_the_cloth(world, geometry):
    """A flap lying on the lower layer has its vertices about two vertex radii above it (~9 mm);
    the old recipe (ironing drags, any corner) left it standing at a median of 15–29 mm."""
    rest, triangles, _ = geometry
    load_task(world, "hard", SEED)
    heights = flap_heights(world.cloth_vertices(), rest, triangles, world.config.corner_vertices)
    assert len(heights) > 40, "the flap is a corner of about 1/8 of the cloth"
    assert np.median(heights) < 0.012
    assert np.percentile(heights, 90) < 0.018


@pytest.mark.parametrize("xy", [(0.5, 0.0), (0.5083, 0.0083)], ids=["on-a-vertex", "mid-cell"])
def test_a_pressed_finger_rests_on_the_cloth_and_the_cloth_on_the_table(world, xy):
    """The press is carried by the cloth: before the contacts were stiffened the ball went through
    the cloth onto the table (centre at its radius) and squeezed the cloth 4.6–5 mm into it."""
    world.reset_flat()
    xy = np.array(xy)
    world.teleport_finger((xy[0], xy[1], world.touch_height(xy)))
    with world.lock:
        world.data.ctrl[2] = -0.05  # pressed with the capped force, as press_drag_lift does
    world.simulate(0.5)
    radius = world.config.vertex_radius
    vertices = world.cloth_vertices()
    under = np.linalg.norm(vertices[:, :2] - xy, axis=1) < world.config.finger_radius
    assert world.finger_position()[2] > world.config.finger_radius + radius
    assert vertices[under, 2].min() > radius - 0.002
    world.reset_flat()


def test_pushes_drag_the_cloth_under_the_finger(world):
    """The finger grips the cloth harder than the table holds it (friction 1.2 against 0.8 at a
    3 N press), so the cloth under the ball goes with it. Measured over an inward, an outward and a
    sideways drag of 88 mm on flat cloth: the vertex under the ball follows 56 % of the drag
    (at friction 1.0 against 0.8 and 1 N the ball slid over the cloth: 39 %)."""
    followed = []
    for start, end in [((0.40, 0.0), (0.488, 0.0)), ((0.40, 0.0), (0.312, 0.0)), ((0.5, 0.05), (0.5, 0.138))]:
        world.reset_flat()
        start, end = np.array(start), np.array(end)
        before = world.cloth_vertices()
        under = int(np.argmin(np.linalg.norm(before[:, :2] - start, axis=1)))
        world.press_drag_lift(start, end)
        moved = np.linalg.norm(world.cloth_vertices()[under, :2] - before[under, :2])
        followed.append(moved / np.linalg.norm(end - start))
    world.reset_flat()
    assert np.mean(followed) > 0.47


def test_a_quarter_turn_moves_the_cloth_rigidly_and_four_undo_it(world, geometry):
    rest, triangles, _ = geometry
    load_task(world, "easy", SEED)
    before = world.cloth_vertices()
    world.turn_cloth(1)
    turned = world.cloth_vertices()
    middle = mesh.footprint_centre(before)
    expected = middle + (before[:, :2] - middle) @ np.array([[0.0, 1.0], [-1.0, 0.0]])
    assert np.allclose(turned[:, :2], expected, atol=1e-9)
    assert np.allclose(turned[:, 2], before[:, 2], atol=1e-12)
    assert mesh.flipped_fraction(turned, rest, triangles) == mesh.flipped_fraction(before, rest, triangles)
    for _ in range(3):
        world.turn_cloth(1)
    assert np.allclose(world.cloth_vertices(), before, atol=1e-12)
