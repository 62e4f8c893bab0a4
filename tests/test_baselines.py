"""The baselines and ablations differ from mWORD only where they claim to, and a refused proposal
is not the end for a policy with alternatives (simulated easy task, development seed 0)."""

import dataclasses

import numpy as np
import pytest

from app.actions import ActionError, executable_push, to_world
from app.engine import TrialConfig, TrialEngine
from app.policies import PolicyContext, make_policy
from app.policies.fallback import MAX_DRAWS, NothingExecutable
from app.records import StopCode
from perception import MwordConfig, StretchConfig, analyze
from perception.mword import ranked_proposals
from robot.geometry import pixels_to_plane
from robot.protocols import TargetRefused
from robot.rig import Rig
from robot.sim.rig import open_sim_rig
from robot.sim.robot import SimRobot
from robot.workspace import Workspace

IMAGE_POLICIES = ["mword", "mword-radial", "mword-literal", "outward-random", "random"]
SEED = 0


@pytest.fixture(scope="module")
def rig():
    with open_sim_rig() as opened:
        yield opened


def engine_on(rig: Rig, tmp_path, mword: MwordConfig | None = None) -> TrialEngine:
    engine = TrialEngine(rig, sessions_root=tmp_path)
    engine.start_trial("test", "easy", SEED, config=TrialConfig(mword=mword or MwordConfig()))
    return engine


def boxed(rig: Rig, lower, upper) -> Rig:
    """The same simulated world with a robot whose workspace box is (lower, upper): the real guard
    then refuses every push that leaves the box."""
    return Rig(
        "sim",
        rig.camera,
        SimRobot(rig.world, workspace=Workspace(lower, upper)),
        rig.table,
        rig.tasks,
        rig.world,
    )


def radial_push(start, end, com) -> bool:
    """Whether the push start → end points straight away from `com` (2-D cross product ~0)."""
    (ou, ov), (pu, pv) = np.subtract(start, com), np.subtract(end, start)
    return abs(ou * pv - ov * pu) < 1e-6 * np.hypot(ou, ov) * np.hypot(pu, pv) and ou * pu + ov * pv > 0


def decide(name: str, rig: Rig, engine: TrialEngine, seed: int = SEED):
    return make_policy(name, PolicyContext(engine.config.mword, seed, rig)).decide(engine.last)


@pytest.mark.parametrize("name", ["mword", "mword-radial", "mword-literal"])
def test_a_policy_checks_its_proposals_with_the_trials_own_shortening_rule(name, rig, tmp_path):
    """A box that cuts the first push at about 60 % of its length: the default rule (shorten to no
    less than half) executes it shortened; a trial that allows no shortening refuses it, and its
    policy — built by the engine for that trial — moves on to a push the engine will execute."""
    engine = engine_on(rig, tmp_path)
    frame = engine.last.frame
    first = decide(name, rig, engine)
    push = to_world(first, frame, rig.table)
    end = np.add(push.point[:2], np.multiply(push.direction, push.distance))
    axis = int(np.argmax(np.abs(push.direction)))
    cut = push.point[axis] + 0.6 * (end[axis] - push.point[axis])
    lower, upper = list(rig.world.config.workspace_lower), list(rig.world.config.workspace_upper)
    if end[axis] > push.point[axis]:
        upper[axis] = cut
    else:
        lower[axis] = cut
    cut_rig = boxed(rig, tuple(lower), tuple(upper))
    executable_push(first, frame, cut_rig.table, cut_rig.robot.check_push)  # shortened: allowed
    with pytest.raises(TargetRefused):
        executable_push(first, frame, cut_rig.table, cut_rig.robot.check_push, min_fraction=1.0)
    engine.close()
    strict = TrialEngine(cut_rig, sessions_root=tmp_path)
    strict.start_trial("test", "easy", SEED, config=TrialConfig(min_push_fraction=1.0))
    action = make_policy(name, strict.policy_context(SEED)).decide(strict.last)
    assert action.tries > 1 and action.start != first.start
    executable_push(action, frame, cut_rig.table, cut_rig.robot.check_push, min_fraction=1.0)
    strict.close()


@pytest.mark.parametrize("name", IMAGE_POLICIES)
def test_every_image_policy_pushes_mwords_distance_through_the_engines_one_path(name, rig, tmp_path):
    """Stretch by magnitude, so mWORD's distance on this frame is not the fixed setting: a policy
    that used `stretch.fixed_px` (or any distance of its own) fails here."""
    mword = MwordConfig(stretch=StretchConfig(mode="magnitude"))
    engine = engine_on(rig, tmp_path, mword)
    observation = engine.last
    distance = observation.result.stretch_distance_px
    assert mword.stretch.min_px < distance < mword.stretch.max_px and distance != mword.stretch.fixed_px
    action = decide(name, rig, engine)
    assert action.source == name and action.frame_index == observation.frame.index
    # to 1e-3 px: mWORD's stretch direction is stored as float32
    assert action.length_px == pytest.approx(distance, abs=1e-3)
    assert action.length_px == pytest.approx(decide("mword", rig, engine).length_px, abs=1e-3)
    planned = executable_push(action, observation.frame, rig.table, rig.robot.check_push)
    record = engine.execute(action)
    metres = record.action.metres
    sent = (metres.point, metres.direction, metres.distance, metres.requested_distance)
    assert sent == (planned.point, planned.direction, planned.distance, planned.requested_distance)
    assert metres.requested_distance == pytest.approx(to_world(action, observation.frame, rig.table).distance)
    assert record.action.tries == action.tries  # how many proposals the policy checked is on record
    engine.close()


def test_the_ablations_keep_mwords_point_or_its_analysis_and_push_radially(rig, tmp_path):
    engine = engine_on(rig, tmp_path)
    result = engine.last.result
    mword, radial = decide("mword", rig, engine), decide("mword-radial", rig, engine)
    assert mword.tries == 1 and mword.start == result.operation_point and mword.end == result.stretch_end
    assert radial.start == mword.start
    assert radial_push(radial.start, radial.end, result.com)

    literal = analyze(
        engine.last.frame.image, dataclasses.replace(engine.config.mword, mode="thesis-literal")
    )
    assert decide("mword-literal", rig, engine).start == literal.operation_point
    engine.close()


def test_outward_random_draws_a_cloth_pixel_from_the_trials_seed_and_pushes_it_outward(rig, tmp_path):
    engine = engine_on(rig, tmp_path)
    result = engine.last.result
    actions = [decide("outward-random", rig, engine, seed) for seed in (0, 0, 1)]
    assert actions[0] == actions[1] and actions[0].start != actions[2].start
    for action in actions:
        u, v = action.start
        assert result.mask[int(v), int(u)]
        assert radial_push(action.start, action.end, result.com)
    engine.close()


def test_random_keeps_its_stream_when_the_first_draw_is_executable(rig, tmp_path):
    """The redraw only draws again on a refusal: the first push is the one the old policy drew,
    so earlier paired results on the same seeds stay comparable."""
    engine = engine_on(rig, tmp_path)
    result = engine.last.result
    rows, cols = np.nonzero(result.mask)
    rng = np.random.default_rng(SEED)
    index, angle = int(rng.integers(len(rows))), float(rng.uniform(0, 2 * np.pi))
    action = decide("random", rig, engine)
    assert action.tries == 1 and action.start == (float(cols[index]), float(rows[index]))
    assert np.subtract(action.end, action.start) == pytest.approx(
        result.stretch_distance_px * np.array([np.cos(angle), np.sin(angle)])
    )
    engine.close()


@pytest.mark.parametrize("name", ["mword", "mword-radial", "mword-literal"])
def test_mword_falls_back_to_the_next_block_the_robot_can_execute(name, rig, tmp_path):
    engine = engine_on(rig, tmp_path)
    frame = engine.last.frame
    first = decide(name, rig, engine)
    assert first.tries == 1
    start = to_world(first, frame, rig.table).point
    # a box that ends 1 cm short of the first push's start, on the side of the table it lies
    lower, upper = list(rig.world.config.workspace_lower), list(rig.world.config.workspace_upper)
    if start[1] < 0:
        lower[1] = start[1] + 0.01
    else:
        upper[1] = start[1] - 0.01
    narrow = boxed(rig, tuple(lower), tuple(upper))
    policy = make_policy(name, PolicyContext(engine.config.mword, SEED, narrow))
    action = policy.decide(engine.last)
    assert action.tries > 1 and action.start != first.start
    executable_push(action, frame, narrow.table, narrow.robot.check_push)  # does not raise
    # the blocks in order of magnitude, each with the push the policy would make from it
    candidates = list(policy._candidates(engine.last, policy.ranked(engine.last)))
    ranked = list(ranked_proposals(policy.ranked(engine.last), policy.context.mword))
    assert [c.start for c in candidates] == [p.operation_point for p in ranked]
    assert (candidates[action.tries - 1].start, candidates[action.tries - 1].end) == (
        action.start,
        action.end,
    )
    for earlier in candidates[: action.tries - 1]:
        with pytest.raises(TargetRefused):
            executable_push(earlier, frame, narrow.table, narrow.robot.check_push)
    engine.close()


@pytest.mark.parametrize("name", ["random", "outward-random"])
def test_a_stochastic_policy_draws_again_when_its_push_is_refused(name, rig, tmp_path):
    """A box that ends at the cloth's centre refuses about half the draws: over ten decisions on
    the same frame some needed more than one draw, and every push returned is executable."""
    engine = engine_on(rig, tmp_path)
    frame, result = engine.last.frame, engine.last.result
    table_z = rig.table.cloth_top_z
    com = pixels_to_plane(frame.intrinsics, frame.base_T_cam, np.array([result.com]), table_z)[0]
    lower = list(rig.world.config.workspace_lower)
    lower[1] = float(com[1])
    half = boxed(rig, tuple(lower), rig.world.config.workspace_upper)
    policy = make_policy(name, PolicyContext(engine.config.mword, SEED, half))
    actions = [policy.decide(engine.last) for _ in range(10)]
    assert max(a.tries for a in actions) > 1 and all(1 <= a.tries <= MAX_DRAWS for a in actions)
    for action in actions:
        executable_push(action, frame, half.table, half.robot.check_push)  # does not raise
    engine.close()


@pytest.mark.parametrize("name", IMAGE_POLICIES)
def test_a_trial_ends_refused_only_when_nothing_executable_is_left(name, rig, tmp_path):
    """A box 1 cm deep at the robot's base holds no cloth: every proposal is refused, each block
    (mWORD) or each of MAX_DRAWS draws (the stochastic ones) was tried, and the trial ends."""
    engine = engine_on(rig, tmp_path)
    lower = rig.world.config.workspace_lower
    nowhere = boxed(rig, lower, (lower[0] + 0.01, *rig.world.config.workspace_upper[1:]))
    policy = make_policy(name, PolicyContext(engine.config.mword, SEED, nowhere))
    with pytest.raises(NothingExecutable, match="none of") as refused:
        policy.decide(engine.last)
    if name in ("random", "outward-random"):
        assert f"none of {MAX_DRAWS} proposed" in str(refused.value)
    else:
        blocks = int(np.count_nonzero(policy.ranked(engine.last).magnitude > 0))
        assert f"none of {blocks} proposed" in str(refused.value)
    assert isinstance(refused.value, ActionError) and isinstance(refused.value, TargetRefused)
    stop = engine.run_policy(policy)
    assert stop.code is StopCode.REFUSED and "none of" in stop.detail and engine.trial.steps == 0
    engine.close()
