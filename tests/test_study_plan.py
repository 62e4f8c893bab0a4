"""`mword study plan`: the schedule's properties — complete, counterbalanced across participants
(each arm first equally often), ABBA within each participant — the file round-trips, and bad
designs or plan files are one-line errors."""

import json
from collections import Counter
from itertools import product

import pytest

from app.cli import main
from app.study import StudyDesign, load_plan, write_plan
from perception.errors import ConfigError


@pytest.mark.parametrize(
    "participants, arms, repeats",
    [("A,B,C,D", "human,mword", 1), ("A,B,C", "human,human-assisted,mword", 2), ("P1,P2", "mword,human", 3)],
)
def test_every_participant_meets_every_unit_under_every_arm_once_and_each_arm_leads_equally(
    participants, arms, repeats
):
    design = StudyDesign.parse(participants, "easy,hard", "0,1", arms, repeats)
    plan = design.plan()
    trials = plan.trials
    assert [t.index for t in trials] == list(range(1, len(trials) + 1))
    cells = Counter((t.participant, t.task, t.seed, t.replicate, t.arm) for t in trials)
    expected = set(product(design.participants, ("easy", "hard"), (0, 1), range(1, repeats + 1), design.arms))
    assert set(cells) == expected and set(cells.values()) == {1}
    first = Counter(next(t.arm for t in trials if t.participant == p) for p in design.participants)
    assert set(first) == set(design.arms) and len(set(first.values())) == 1  # across participants
    for p in design.participants:  # ABBA: the unit's arms are consecutive, alternately reversed
        mine = [t for t in trials if t.participant == p]
        blocks = [mine[i : i + len(design.arms)] for i in range(0, len(mine), len(design.arms))]
        assert all(len({(t.task, t.seed, t.replicate) for t in block}) == 1 for block in blocks)
        orders = [tuple(t.arm for t in block) for block in blocks]
        assert all(b == a[::-1] for a, b in zip(orders, orders[1:], strict=False))
    # a participant's trials are one block, so the controller walks one person at a time
    assert [t.participant for t in trials] == sorted(
        (t.participant for t in trials), key=design.participants.index
    )


def test_the_plan_file_round_trips_and_the_command_writes_it(tmp_path, capsys):
    out = tmp_path / "study" / "study.json"
    argv = ["study", "plan", "--participants", "A,B", "--tasks", "easy", "--seeds", "0,1", "--out", str(out)]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["trials"] == 8 and summary["first_arm"] == {"A": "human", "B": "mword"}
    raw = json.loads(out.read_text())
    assert list(raw) == ["trials"]
    assert set(raw["trials"][0]) == {"index", "participant", "task", "seed", "arm", "replicate"}
    plan = load_plan(out)
    write_plan(plan, tmp_path / "again.json")
    assert (
        load_plan(tmp_path / "again.json")
        == plan
        == StudyDesign.parse("A,B", "easy", "0,1", "human,mword", 1).plan()
    )


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--participants", "A,B,C"], "give a multiple of 2 participants"),
        (["--participants", "A,A"], "A given more than once"),
        (["--participants", "A,B c"], "'B c' is not a label"),
        (["--participants", "A,B", "--arms", "human,robot"], "unknown robot"),
        (["--participants", "A,B", "--tasks", "medium"], "unknown medium"),
        (["--participants", "A,B", "--repeats", "0"], "--repeats 0"),
        (["--participants", "A,B", "--seeds", "3-1"], "the range 3-1 is empty"),
    ],
)
def test_bad_designs_are_one_line_errors_and_write_nothing(argv, message, tmp_path, capsys):
    argv = ["study", "plan", "--seeds", "0,1", *argv, "--out", str(tmp_path / "study.json")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "study.json").exists()


def planned(**changes):
    return {
        "index": 1,
        "participant": "A",
        "task": "easy",
        "seed": 0,
        "arm": "human",
        "replicate": 1,
        **changes,
    }


@pytest.mark.parametrize(
    "trials, message",
    [
        (
            [{"index": 2, "participant": "A", "task": "easy", "seed": 0, "arm": "human", "replicate": 1}],
            "index 2",
        ),
        (
            [{"index": 1, "participant": "A", "task": "easy", "seed": -1, "arm": "human", "replicate": 1}],
            "seed",
        ),
        (
            [{"index": 1, "participant": "A", "task": "easy", "seed": 0, "arm": "robot", "replicate": 1}],
            "'robot'",
        ),
        ([], "no trials"),
    ],
)
def test_a_bad_plan_file_is_one_error_naming_the_file_and_what_is_wrong(trials, message, tmp_path):
    path = tmp_path / "study.json"
    path.write_text(json.dumps({"trials": trials}))
    with pytest.raises(ConfigError, match=message) as error:
        load_plan(path)
    assert str(path) in str(error.value)


def test_serve_refuses_a_bad_study_plan_in_one_line_before_building_anything(tmp_path, capsys):
    path = tmp_path / "study.json"
    path.write_text(json.dumps({"trials": [planned(task="medium")]}))
    assert main(["serve", "--study", str(path), "--port", "0"]) == 2
    err = capsys.readouterr().err
    assert "'medium'" in err and str(path) in err and len(err.strip().splitlines()) == 1


def snapshot(folder, code):
    from app.engine import TrialConfig, TrialSnapshot
    from app.records import Stop

    return TrialSnapshot("human", "easy", 0, folder, TrialConfig(), (0.3,), (0.9,), (), Stop(code))


def test_the_walk_marks_only_finished_trials_and_a_restart_resumes_from_the_progress_file(tmp_path):
    from app.console.study_walk import StudyWalk, progress_path
    from app.records import StopCode

    path = tmp_path / "study.json"
    write_plan(StudyDesign.parse("A,B", "easy", "0", "human,mword", 1).plan(), path)
    walk = StudyWalk(load_plan(path), path)
    first = walk.next_for("A")
    walk.started(first, tmp_path / "s1")
    assert walk.update(snapshot(tmp_path / "s1", StopCode.ESTOP)) is None  # cut short: run again
    assert walk.next_for("A") == first
    walk.started(first, tmp_path / "s2")
    assert walk.update(snapshot(tmp_path / "other", StopCode.OPERATOR)) is None  # not its session
    assert walk.update(snapshot(tmp_path / "s2", StopCode.OPERATOR)) == first
    with open(progress_path(path), "a") as handle:
        handle.write('{"index": 2, "sess')  # a crash mid-line: that trial was never marked
    again = StudyWalk(load_plan(path), path)
    assert again.done == {1: str(tmp_path / "s2")} and again.next_for("A").index == 2
    assert again.status() == "study: 1 of 4 trials done"
    second = again.next_for("A")
    again.started(second, tmp_path / "s3")
    again.update(snapshot(tmp_path / "s3", StopCode.FLAT))
    assert StudyWalk(load_plan(path), path).done == {1: str(tmp_path / "s2"), 2: str(tmp_path / "s3")}
    with pytest.raises(ConfigError, match="participant 'C' is not in"):
        again.next_for("C")
