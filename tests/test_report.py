"""`mword report`: Table I from real sessions — simulated ones of two actors, and ones recorded
through the Franka backend on its stand-in — with every replicate counted, the thesis's row beside
ours, paired comparisons, incomplete sessions listed and bad ones skipped in one line each."""

import csv
import json
from pathlib import Path

from app.actions import PixelAction
from app.cli import main
from app.engine import StopRule, TrialConfig, TrialEngine
from app.policies import PolicyContext, make_policy
from app.records import StopCode, TrialLabels
from robot.sim.rig import open_sim_rig

from .test_franka import engine_on_the_franka


def mword_push(engine: TrialEngine, source: str) -> PixelAction:
    """mWORD's proposal on the last frame, pixel for pixel, as `source`'s action (what a human
    could click): the same push from the same state, so the pair's difference is exactly 0."""
    proposal = engine.propose(make_policy("mword", PolicyContext(engine.config.mword, 0, engine.rig)))
    return PixelAction(proposal.start, proposal.end, source, proposal.frame_index)


def record_sim_sessions(root: Path) -> None:
    """Participant A's two human replicates of easy seed 0 (one push each, then the stop rule),
    mWORD on the same state, participant B's human trial cut short by the console closing, and
    garbage."""
    one_step = TrialConfig(stop=StopRule(max_steps=1))
    with open_sim_rig() as rig:
        engine = TrialEngine(rig, sessions_root=root)
        try:
            for replicate in (1, 2):
                labels = TrialLabels(participant="A", condition="human", shown_layers=[], replicate=replicate)
                engine.start_trial(
                    "human", "easy", 0, out=root / f"human-{replicate}", config=one_step, labels=labels
                )
                engine.execute(mword_push(engine, "human"))
            engine.start_trial("mword", "easy", 0, out=root / "mword", config=one_step)
            engine.run_policy(make_policy("mword", PolicyContext(engine.config.mword, 0, rig)))
            engine.start_trial(
                "human", "easy", 0, out=root / "human-closed", labels=TrialLabels(participant="B")
            )
            engine.execute(mword_push(engine, "human"))
        finally:
            engine.close()  # participant B's trial is still running: recorded as closed
    (root / "broken").mkdir()
    (root / "broken" / "session.json").write_text("{not json")


def report(capsys, *argv: str) -> tuple[str, dict, str]:
    assert main(["report", *argv]) == 0
    run = capsys.readouterr()
    return run.out, json.loads(run.out.strip().splitlines()[-1]), run.err


def test_a_report_on_sim_sessions_of_two_actors_counts_every_replicate_beside_the_thesis(tmp_path, capsys):
    sessions = tmp_path / "sessions"
    record_sim_sessions(sessions)
    out, files, err = report(capsys, str(sessions), "--out", str(tmp_path / "report"))
    assert (files["counted"], files["incomplete"], files["skipped"]) == (3, 1, 1)
    (line,) = err.strip().splitlines()  # the garbage session, in one line
    assert line.startswith("mword report: skipped ") and "broken: " in line and "not valid JSON" in line
    table = (tmp_path / "report" / "table1.md").read_text()
    assert table in out
    assert "| mword | – | easy | 1 | 1.00 |" in table and "| 5.33 / 0.335 |" in table
    assert "| human | A | easy | 2 | 1.00 [1.000, 1.000] |" in table and "| 4.33 / 0.332 |" in table
    assert "| WORD (mWORD) | hard | – | 0.286 |" in table and "| Human | hard | – | 0.297 |" in table
    assert "| easy | A | mword − human | 2 | +0.000 [0.000, 0.000] | 0 / 2 / 0 |" in table  # same push
    assert "human-closed: human, participant B, easy, 1 step(s), closed" in table
    trials = list(csv.DictReader((tmp_path / "report" / "trials.csv").open()))
    assert sorted((t["counted"], t["participant"], t["replicate"]) for t in trials) == [
        ("incomplete", "B", ""),
        ("yes", "", ""),
        ("yes", "A", "1"),
        ("yes", "A", "2"),
    ]


def test_a_report_on_franka_sessions_groups_by_task_and_cloth_and_pairs_by_replicate(tmp_path, capsys):
    engine, _, _, push = engine_on_the_franka(tmp_path)
    start, end = push.start, push.end
    try:
        engine.capture_reference()
        for actor, cloth, replicate in [
            ("human", "towel", 1),
            ("mword", "towel", 1),
            ("human", "towel", 2),
            ("human", "denim", 1),
        ]:
            labels = TrialLabels(participant="A", cloth=cloth, replicate=replicate)
            engine.start_trial(actor, "easy", labels=labels)
            engine.execute(PixelAction(start, end, actor))
            engine.stop_trial(StopCode.OPERATOR, "the operator ended the trial")
    finally:
        engine.close()
    out, files, _ = report(capsys, str(tmp_path / "sessions"), "--out", str(tmp_path / "report"))
    assert (files["counted"], files["incomplete"], files["skipped"]) == (4, 0, 0)
    assert "| human | A | easy · cloth denim | 1 |" in out
    assert "| human | A | easy · cloth towel | 2 |" in out and "| mword | A | easy · cloth towel | 1 |" in out
    # only replicate 1 on the towel pairs: the other human trials started from other crumples
    assert "| easy · cloth towel | A | mword − human | 1 |" in out
    assert "cloth denim | A | mword" not in out
