"""The mesh oracle plans on a private copy of the world and flattens an easy task."""

from itertools import islice

import numpy as np
import pytest

from perception import analyze
from robot.protocols import TargetRefused
from robot.sim import SimWorld, mesh
from robot.sim.camera import SimCamera
from robot.sim.oracle import MeshOracle, choose_index, rigid_fit
from robot.sim.tasks import load_task

SEED = 5


def test_rigid_fit_recovers_a_rotation_and_shift():
    rng = np.random.default_rng(0)
    source = rng.normal(size=(50, 2))
    angle = 0.7
    rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    target = source @ rotation.T + [0.3, -0.1]
    assert np.allclose(rigid_fit(source, target), target)


def test_the_oracle_flattens_an_easy_task_without_touching_the_live_world():
    world = SimWorld()
    load_task(world, "easy", SEED)
    triangles, center = mesh.triangles(world.model), world.config.cloth_center
    flat = mesh.top_coverage(SimWorld().cloth_vertices(), triangles, center)
    oracle = MeshOracle(world.config, candidates=4)
    initial = mesh.top_coverage(world.cloth_vertices(), triangles, center) / flat
    relative = initial
    for _ in range(8):
        before = world.get_state()
        start, end = oracle.plan(world)
        assert np.array_equal(world.get_state(), before), "planning moved the live cloth"
        world.press_drag_lift(start, end)
        world.simulate(0.2)
        relative = mesh.top_coverage(world.cloth_vertices(), triangles, center) / flat
        if relative > 0.99:
            break
    assert initial < 0.95 and relative > 0.97


def test_the_oracle_only_proposes_allowed_pushes():
    world = SimWorld()
    load_task(world, "easy", SEED)
    oracle = MeshOracle(world.config, candidates=4)
    proposals = list(islice(oracle.proposals(world.cloth_vertices()), 8))
    refused = {tuple(np.round(e, 9)) for _, e in proposals[::2]}  # every other candidate refused
    start, end = oracle.plan(world, fit=lambda s, e: None if tuple(np.round(e, 9)) in refused else e)
    assert any(np.allclose(end, e) for _, e in proposals[1::2])


def test_the_oracle_simulates_and_returns_the_push_as_the_robot_would_shorten_it():
    world = SimWorld()
    load_task(world, "easy", SEED)
    oracle = MeshOracle(world.config, candidates=2)
    halves = [(s, s + (e - s) / 2) for s, e in islice(oracle.proposals(world.cloth_vertices()), 2)]
    start, end = oracle.plan(world, fit=lambda s, e: s + (e - s) / 2)  # a reach that halves every push
    assert any(np.allclose(start, s) and np.allclose(end, e) for s, e in halves)


def test_when_every_push_toward_the_flat_shape_is_refused_the_oracle_drags_the_cloth_back():
    world = SimWorld()
    load_task(world, "easy", SEED)
    oracle = MeshOracle(world.config, candidates=2)
    with pytest.raises(TargetRefused, match="every candidate"):  # centred: nothing to drag back
        oracle.plan(world, fit=lambda s, e: None)
    world.shift_cloth(np.array([-0.06, 0.02]))  # slid toward the robot by earlier pushes
    centre = mesh.footprint_centre(world.cloth_vertices())
    start, end = oracle.plan(world, fit=lambda s, e: e if np.allclose(s, centre) else None)
    assert np.allclose(start, centre)
    assert np.allclose(end - start, [0.06, -0.02], atol=1e-6)


def test_the_oracle_scores_only_the_cloth_the_camera_sees():
    """rC is measured by the camera, so cloth slid out of its view counts as lost in the lookahead
    too (scored over the whole table, the oracle once slid a cloth out of view for rC 0.76)."""
    world = SimWorld()
    camera = SimCamera(world)
    oracle = MeshOracle(world.config)
    away = (np.array([0.5, -0.30]), np.array([0.5, -0.27]))  # a drag on the bare table
    ratios = []
    for shift in (0.0, 0.20):  # the cloth's edge at y = 0.40 m, 5 cm beyond the view's
        world.reset_flat()
        world.shift_cloth(np.array([0.0, shift]))
        ((coverage, _, _),) = oracle._dragged(world.get_state(), [away])
        ratios.append(coverage / analyze(camera.read().image).coverage)
    camera.close()
    assert ratios[1] == pytest.approx(ratios[0], rel=0.02)


def test_a_push_run_from_a_shared_press_and_drag_is_the_push_run_alone():
    """The oracle presses once per start and runs the drag steps a vertex's short and long push
    have in common once. The short push runs its own controls from the saved press: bit for bit
    the push alone. The long one ran those steps along the short's line, whose targets differ in
    the last bits, and this cloth is chaotic (a 1e-12 m shift of a drag's end moves vertices 7 mm
    by its end, dev seed 5), so it must match in what the oracle scores: coverage."""
    world = SimWorld()
    load_task(world, "easy", SEED)
    state = world.get_state()
    oracle = MeshOracle(world.config)
    short, long = list(islice(oracle.proposals(world.cloth_vertices()), 2))
    assert np.allclose(short[0], long[0]) and not np.allclose(short[1], long[1])
    alone = []
    for start, end in (short, long):
        world.set_state(state)
        world.drag(world.press(start), np.array([start, end]))
        alone.append(world.cloth_vertices())
    (short_coverage, short_state, _), (long_coverage, _, _) = oracle._dragged(state, [short, long])
    world.set_state(short_state)
    assert np.array_equal(world.cloth_vertices(), alone[0])
    triangles, center, extent = (
        mesh.triangles(world.model),
        world.config.cloth_center,
        world.config.view_extent,
    )
    assert short_coverage == mesh.top_coverage(alone[0], triangles, center, extent)
    assert long_coverage == pytest.approx(mesh.top_coverage(alone[1], triangles, center, extent), rel=0.003)


def test_near_ties_on_coverage_go_to_the_lower_wrinkle_height():
    coverages, heights = [0.950, 0.9495, 0.90], [0.006, 0.002, 0.0]
    assert choose_index(coverages, heights) == 1, "within the tie, the flatter cloth"
    assert choose_index(coverages, heights, tie=0.0001) == 0, "beyond it, coverage decides"
    assert choose_index([0.90, 0.96], [0.0, 0.01]) == 1, "height never outweighs a real coverage gain"
