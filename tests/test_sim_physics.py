"""Mesh-level physics of the simulated cloth: no self-intersection, tasks as the thesis defines
them (easy: no fold-overs; hard: a corner folded over), and builds the e-stop cannot cut short."""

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
    rest = np.array([world.config.rest_position(v) for v in range(world.config.grid**2)])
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
    middle = (vertices[:, :2].min(axis=0) + vertices[:, :2].max(axis=0)) / 2
    assert np.linalg.norm(middle - world.config.cloth_center) < 0.005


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
