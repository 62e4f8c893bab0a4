"""The trial engine and sessions without a browser, on the simulated world."""

import dataclasses
import json

import numpy as np
import pytest

from app.actions import ActionError, PixelAction, to_world
from app.engine import EngineBusy, StopRule, TrialConfig, TrialEngine
from app.policies import PolicyContext, available_policies, make_policy
from app.records import FORMAT_VERSION, StopCode
from app.session import SessionError, load_session
from perception.errors import ConfigError
from robot.geometry import project_points
from robot.protocols import TargetRefused
from robot.sim.rig import open_sim_rig

from .sim_estop import EStopAt


@pytest.fixture(scope="module")
def rig():
    with open_sim_rig() as rig:
        yield rig


@pytest.fixture
def engine(rig, tmp_path):
    engine = TrialEngine(rig, sessions_root=tmp_path)
    yield engine
    engine.close()
    rig.robot.reset_stop()


def policy(engine, name, seed=0):
    return make_policy(name, PolicyContext(engine.config.mword, seed, engine.rig))


def test_policies_are_discovered_by_name():
    assert {"mword", "random"} <= set(available_policies())
    with pytest.raises(ConfigError, match="unknown policy"):
        make_policy("nope", PolicyContext(TrialConfig().mword, 0, None))


def test_a_trial_records_step_zero_then_each_action(engine, tmp_path):
    trial = engine.start_trial("mword", "easy", 0)
    assert trial.folder.parent == tmp_path
    session = load_session(trial.folder)
    assert session.header.format_version == FORMAT_VERSION == 2
    assert session.header.task == "easy" and session.header.seed == 0
    assert session.header.reference_coverage == pytest.approx(engine.reference_coverage)
    assert session.header.camera.intrinsics.width == 720
    assert len(session.steps) == 1 and session.steps[0].action is None and session.outcome is None
    action = engine.propose(policy(engine, "mword"))
    record = engine.execute(action)
    session = load_session(trial.folder)
    assert [s.step for s in session.steps] == [0, 1]
    step = session.steps[1]
    assert step == record and step.policy == "mword" and not step.estopped
    assert step.action.pixels.start == action.start
    metres = step.action.metres
    assert metres.distance == pytest.approx(0.087, abs=0.01) and not step.action.shortened
    assert step.relative_coverage == pytest.approx(step.coverage / engine.reference_coverage)
    assert session.frame_path(step).is_file()
    assert step.mword.operation_point is not None
    assert session.header.actors == ["mword"]


def test_the_stop_rule_ends_a_policy_run(engine):
    engine.start_trial("random", "easy", 1, config=TrialConfig(stop=StopRule(max_steps=2)))
    stop = engine.run_policy(policy(engine, "random", seed=1))
    assert engine.trial.steps <= 2
    assert stop.code in (StopCode.STEP_LIMIT, StopCode.FLAT, StopCode.REFUSED)
    with pytest.raises(ActionError, match="stopped"):
        engine.execute(PixelAction((360, 360), (400, 360), "human"))


def test_stop_rule_thresholds():
    rule = StopRule(0.99, 8)
    assert rule.stop(3, 0.995).code is StopCode.FLAT
    assert rule.stop(8, 0.5).code is StopCode.STEP_LIMIT
    assert rule.stop(3, 0.99) is None


def test_bad_actions_are_refused_and_nothing_is_logged(engine):
    trial = engine.start_trial("human", "easy", 0)
    world = engine.rig.world
    before = world.get_state()
    bad = [
        (PixelAction((-5, 10), (40, 10), "human"), ActionError, "off the"),
        (PixelAction((360, 360), (360, 360), "human"), ActionError, "zero length"),
        (PixelAction((715, 360), (790, 360), "human"), TargetRefused, "outside the workspace|reach"),
    ]
    for action, error, message in bad:
        with pytest.raises(error, match=message):
            engine.execute(action)
    assert len(load_session(trial.folder).steps) == 1
    assert np.array_equal(world.get_state(), before)
    with pytest.raises(ActionError, match="same place"):
        PixelAction.from_clicks((100, 100), (100.5, 100), 90)


def test_a_push_leaving_the_reach_is_shortened_to_its_edge_or_refused_if_configured(engine):
    trial = engine.start_trial("human", "easy", 0)
    frame = engine.last.frame
    table = engine.rig.table
    finger_z = table.finger_center_z
    start, end = project_points(
        frame.intrinsics,
        frame.base_T_cam,
        np.array([[0.31, 0.0, table.cloth_top_z], [0.21, 0.0, table.cloth_top_z]]),
    )
    toward_the_base = PixelAction(tuple(start), tuple(end), "human")  # 0.10 m, the reach ends at x ≈ 0.25
    trial.config = dataclasses.replace(trial.config, min_push_fraction=1.0)
    with pytest.raises(TargetRefused, match="out of the Panda's reach"):
        engine.execute(toward_the_base)
    trial.config = dataclasses.replace(trial.config, min_push_fraction=0.5)
    record = engine.execute(toward_the_base)
    metres = record.action.metres
    assert metres.requested_distance == pytest.approx(0.10, abs=0.002)
    assert metres.distance == pytest.approx(0.06, abs=0.003) and record.action.shortened
    assert record.robot.end[0] >= 0.25 and metres.point[2] == pytest.approx(finger_z)
    assert load_session(trial.folder).steps[-1].action.metres == metres


def test_a_second_action_while_moving_is_refused(engine):
    engine.start_trial("mword", "easy", 0)
    ticket = engine.gate.claim("pushing")
    try:
        with pytest.raises(EngineBusy, match="busy \\(pushing\\)"):
            engine.execute(PixelAction((360, 360), (400, 360), "human"))
        with pytest.raises(EngineBusy):
            engine.start_trial("mword", "easy", 0)
    finally:
        engine.gate.release(ticket)


def test_partial_and_corrupt_sessions(engine, tmp_path):
    trial = engine.start_trial("mword", "easy", 0)
    engine.execute(engine.propose(policy(engine, "mword")))
    engine.close()
    steps = trial.folder / "steps.jsonl"
    steps.write_text(steps.read_text() + '{"step": 2, "cover')  # crash mid-write
    session = load_session(trial.folder)
    assert len(session.steps) == 2 and session.truncated
    lines = steps.read_text().splitlines()
    steps.write_text(lines[0] + "\nnot json\n")
    with pytest.raises(SessionError, match=r"steps.jsonl:2: not valid JSON"):
        load_session(trial.folder)
    header = trial.folder / "session.json"
    data = json.loads(header.read_text())
    header.write_text(json.dumps({**data, "format_version": 99}))
    with pytest.raises(SessionError, match="format_version 99"):
        load_session(trial.folder)
    with pytest.raises(SessionError, match="not a session folder"):
        load_session(tmp_path / "elsewhere")


def test_a_pair_starts_both_arms_from_the_identical_state(engine):
    from app.pairing import TrialPair

    pair = TrialPair(engine, "easy", 1, ("mword", "human"))
    assert pair.next_arm() == "mword"
    first_folder = engine.trial.folder
    engine.execute(engine.propose(policy(engine, "mword")))
    assert pair.next_arm() == "human"
    second_folder = engine.trial.folder
    assert second_folder != first_folder
    first, second = load_session(first_folder), load_session(second_folder)
    assert first.steps[0].coverage == second.steps[0].coverage
    assert first.frame_path(first.steps[0]).read_bytes() == second.frame_path(second.steps[0]).read_bytes()
    result = engine.execute(PixelAction.from_clicks((360, 360), (420, 360), engine.config.stretch_px))
    assert result.policy == "human"
    assert pair.next_arm() is None and pair.done
    assert [arm.actor for arm in pair.arms] == ["mword", "human"]
    assert [arm.steps for arm in pair.arms] == [1, 1]
    table = pair.table_markdown()
    assert "| 1 | mword | 1 |" in table and "| 2 | human | 1 |" in table


def test_a_plan_made_on_an_older_frame_is_refused_not_replayed(engine):
    engine.start_trial("mword", "easy", 0)
    stale = engine.propose(policy(engine, "mword"))
    engine.execute(stale)
    with pytest.raises(ActionError, match="plan again"):
        engine.execute(stale)
    assert engine.trial.steps == 1


def test_start_is_refused_while_the_e_stop_is_engaged(engine):
    engine.rig.robot.stop()
    with pytest.raises(ActionError, match="e-stop is engaged"):
        engine.start_trial("mword", "easy", 0)
    assert engine.trial is None
    engine.rig.robot.reset_stop()
    assert engine.start_trial("mword", "easy", 0).steps == 0


def test_a_failed_start_leaves_no_trial_open(engine, tmp_path):
    first = engine.start_trial("mword", "easy", 0)
    with pytest.raises(ConfigError, match="unknown task"):
        engine.start_trial("mword", "medium", 0)
    assert engine.trial is None
    with pytest.raises(ActionError, match="no trial is running"):
        engine.execute(PixelAction((360, 360), (400, 360), "human"))
    outcome = load_session(first.folder).outcome
    assert outcome is not None and outcome.stop.code is StopCode.NEW_TRIAL


def test_the_outcome_is_written_at_the_stop_rule_and_on_close(engine):
    trial = engine.start_trial("random", "easy", 0, config=TrialConfig(stop=StopRule(max_steps=1)))
    engine.run_policy(policy(engine, "random", seed=0))
    outcome = load_session(trial.folder).outcome
    assert outcome.steps == 1
    assert outcome.stop.code in (StopCode.STEP_LIMIT, StopCode.FLAT, StopCode.REFUSED)
    assert outcome.final_coverage == load_session(trial.folder).coverages[-1]
    open_trial = engine.start_trial("human", "easy", 0)
    assert load_session(open_trial.folder).outcome is None
    engine.close()
    assert load_session(open_trial.folder).outcome.stop.code is StopCode.CLOSED


def test_a_push_the_e_stop_interrupts_is_flagged_and_ends_the_trial(engine):
    trial = engine.start_trial("mword", "easy", 0)
    action = engine.propose(policy(engine, "mword"))
    push = to_world(action, engine.last.frame, engine.rig.table)
    with EStopAt(engine.rig.world, engine.rig.robot, push.point[:2], push.direction[:2], 0.02) as e_stop:
        record = engine.execute(action)  # the e-stop comes 2 cm into the drag, at a known step
    assert e_stop.time is not None and record.estopped and record.robot.message.startswith("stopped")
    assert engine.trial.stop.code is StopCode.ESTOP
    session = load_session(trial.folder)
    assert session.steps[-1].estopped and session.outcome.stop.code is StopCode.ESTOP


def test_a_step_whose_frame_cannot_be_written_is_still_recorded(engine):
    import shutil

    trial = engine.start_trial("mword", "easy", 0)
    shutil.rmtree(trial.folder / "frames")
    (trial.folder / "frames").write_text("not a folder")  # every frame write now fails
    record = engine.execute(engine.propose(policy(engine, "mword")))
    assert record.frame is None and "frame not written" in record.frame_error
    assert load_session(trial.folder).steps[-1] == record


def test_random_keeps_one_generator_per_trial_seeded_by_the_trial(engine):
    engine.start_trial("random", "easy", 0)
    first, again = policy(engine, "random", seed=5), policy(engine, "random", seed=5)
    draws = [first.decide(engine.last) for _ in range(3)]
    assert len({d.start for d in draws}) == 3
    assert [again.decide(engine.last) for _ in range(3)] == draws
    assert policy(engine, "random", seed=6).decide(engine.last) != draws[0]


def test_session_files_are_data_not_paths_or_numbers_outside_json(engine):
    trial = engine.start_trial("mword", "easy", 0)
    engine.close()
    steps = trial.folder / "steps.jsonl"
    line = json.loads(steps.read_text())
    steps.write_text(json.dumps({**line, "frame": "../../etc/passwd"}) + "\n")
    session = load_session(trial.folder)
    assert session.frame_path(session.steps[0]) is None
    steps.write_text(json.dumps(line).replace('"coverage": ', '"coverage": NaN, "x": ', 1) + "\n")
    with pytest.raises(SessionError, match="NaN"):
        load_session(trial.folder)
    steps.write_bytes(b'{"step": 0, "coverage": 0.5, "relative_coverage": "\xff"}\n')
    with pytest.raises(SessionError, match="not UTF-8"):
        load_session(trial.folder)
