"""`mword bench` on the simulated world: files, human sessions joining, resume, Ctrl-C, failures, errors."""

import csv
import json
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import cv2
import pytest

from app.actions import PixelAction
from app.cli import main
from app.engine import TrialEngine
from app.evaluation.bench import BenchPlan, resume, run_bench
from app.evaluation.results import TrialResult, is_complete, read_result
from app.evaluation.runners import LocalRunner
from app.evaluation.trials import TrialSpec
from app.records import Stop, StopCode
from app.session import SessionError, load_session
from perception.errors import ConfigError
from robot.sim.rig import open_sim_rig

ROOT = Path(__file__).resolve().parents[1]


def record_human_sessions(root: Path) -> None:
    """One real human session (easy, seed 0, one push, then Done), a copy of it cut to 0 steps, one
    cut off before its outcome (incomplete), and garbage."""
    with open_sim_rig() as rig:
        engine = TrialEngine(rig, sessions_root=root)
        try:
            trial = engine.start_trial("human", "easy", 0)
            result = engine.last.result
            engine.execute(
                PixelAction.from_clicks(result.operation_point, result.stretch_end, engine.config.stretch_px)
            )
            engine.stop_trial(StopCode.OPERATOR, "the participant pressed Done")
        finally:
            engine.close()
    cut = root / "human-cut-off"
    shutil.copytree(trial.folder, cut)
    header = json.loads((cut / "session.json").read_text())
    del header["outcome"]
    (cut / "session.json").write_text(json.dumps(header))
    empty = root / "human-empty"
    shutil.copytree(trial.folder, empty)
    steps = (empty / "steps.jsonl").read_text().splitlines()
    (empty / "steps.jsonl").write_text(steps[0] + "\n")
    (root / "broken").mkdir()
    (root / "broken" / "session.json").write_text("{not json")


def bench(out: Path, humans: Path, *extra: str) -> list[str]:
    return [
        "bench",
        "--policies",
        "mword,random",
        "--baseline",
        "random",
        "--tasks",
        "easy",
        "--max-steps",
        "1",
        "--out",
        str(out),
        "--sessions",
        str(humans),
        *extra,
    ]


def test_a_short_bench_writes_the_files_joins_humans_and_a_rerun_only_redoes_the_torn_trial(tmp_path, capsys):
    humans = tmp_path / "sessions"
    record_human_sessions(humans)
    out = tmp_path / "bench"
    assert main(bench(out, humans, "--seeds", "0-1")) == 0
    run = capsys.readouterr()
    files = json.loads(run.out.strip().splitlines()[-1])
    assert (files["trials"], files["failed"], files["skipped"]) == (5, 0, 3)  # 2 policies × 2 seeds + 1 human
    assert "bench: 100%" in run.err and "mean rC: mword" in run.err  # the progress bar

    first = (out / "results.csv").read_text()
    rows = list(csv.DictReader(first.splitlines()))
    assert {(r["source"], r["policy"]) for r in rows} == {
        ("bench", "mword"),
        ("bench", "random"),
        ("console", "human"),
    }
    for row in rows:
        assert 0 < float(row["relative_coverage"]) < 1.2 and row["stop_reason"] in set(StopCode)
        assert len(row["coverages"].split()) == int(row["steps"]) + 1
        assert len(load_session(row["session"]).steps) == int(row["steps"]) + 1
    table = (out / "results.md").read_text()
    for text in [
        "| Method |",
        "Easy steps",
        "Easy final coverage",
        "Easy rC [95 % CI]",
        "mword (n=2)",
        "human (n=1)",
        "Paired design",
        "| easy | rC (rC) | mword − random | 2 |",
        "| easy | rC (rC) | mword − human | 1 |",
        "human-empty: 0 steps: nobody acted",
        "human-cut-off: incomplete (closed: ended without an outcome",
        "broken: ",
        "not valid JSON",
    ]:
        assert text in table, text
    plot = cv2.imread(str(out / "coverage.png"))
    assert plot is not None and plot.shape[0] > 600 and plot.std() > 10

    # Tear one session as a crash mid-trial would (only step 0 on disk, no outcome), then rerun.
    torn = out / "sessions" / "mword-easy-seed1"
    (torn / "steps.jsonl").write_text((torn / "steps.jsonl").read_text().splitlines()[0] + "\n")
    header = json.loads((torn / "session.json").read_text())
    header.pop("outcome", None)
    (torn / "session.json").write_text(json.dumps(header))
    kept = {p: p.stat().st_mtime_ns for p in (out / "sessions").glob("*/steps.jsonl") if p.parent != torn}
    (out / "results.csv").unlink()
    assert main(bench(out, humans, "--seeds", "0-1")) == 0
    assert "3/4" in capsys.readouterr().err  # three trials were already complete: one ran
    assert {p: p.stat().st_mtime_ns for p in kept} == kept
    assert (out / "results.csv").read_text() == first  # deterministic: the rerun trial gives the same row


def live_processes_in_group(group: int, wait_s: float = 5.0) -> list[str]:
    """Processes of the group still running (zombies waiting for the container's init do not count)."""
    deadline = time.monotonic() + wait_s
    while True:
        listing = subprocess.run(
            ["ps", "-o", "stat=,args=", "-g", str(group)], capture_output=True, text=True
        )
        alive = [
            line for line in listing.stdout.splitlines() if line.strip() and not line.lstrip().startswith("Z")
        ]
        if not alive or time.monotonic() > deadline:
            return alive
        time.sleep(0.2)


@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "kill"])
def test_ctrl_c_cancels_the_queue_and_keeps_every_finished_trial(tmp_path, stop):
    out = tmp_path / "bench"
    command = [
        sys.executable,
        "-m",
        "app.cli",
        *bench(out, tmp_path / "none", "--seeds", "0-3", "--workers", "1", "--policies", "random"),
    ]
    process = subprocess.Popen(
        command,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        start_new_session=True,
        # A shell's background job ignores SIGINT and Python keeps an inherited SIG_IGN: give the
        # bench the default disposition a terminal gives it, however pytest itself was started.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (out / "results.csv").is_file():
        time.sleep(0.2)
    process.send_signal(stop)
    stdout, stderr = process.communicate(timeout=60)
    assert live_processes_in_group(process.pid) == []  # no worker process outlives the bench
    assert process.returncode == 130, stderr[-2000:]
    assert "interrupted" in stderr and "Traceback" not in stderr
    rows = list(csv.DictReader(open(out / "results.csv")))
    assert 1 <= len(rows) < 4  # the queue is cancelled, not run
    for row in rows:
        assert len(load_session(row["session"]).steps) == 2  # step 0 and the one push
    assert "trial(s) not run yet" in (out / "results.md").read_text()
    assert json.loads(stdout.strip().splitlines()[-1])["not_run"] == 4 - len(rows)


def flaky_trial(spec: TrialSpec) -> TrialResult:
    """A stand-in trial (runs in a worker process): seed 1 crashes, the others report a result."""
    if spec.seed == 1:
        raise RuntimeError("the simulator crashed")
    coverages = (0.25, 0.3)
    return TrialResult(
        spec.policy,
        spec.task,
        spec.seed,
        1,
        0.33,
        0.25,
        0.3,
        0.3 / 0.33,
        0.625,
        None,
        Stop(StopCode.STEP_LIMIT, "1 of 1 steps taken"),
        "bench",
        None,
        None,
        str(spec.out),
        coverages,
    )


def test_a_failing_trial_is_recorded_as_failed_and_the_others_go_on(tmp_path):
    plan = BenchPlan(("random",), ("easy",), (0, 1, 2), tmp_path, max_steps=1)
    run = run_bench(plan, LocalRunner(2, flaky_trial))
    assert sorted(r.seed for r in run.report.results) == [0, 2]
    assert [f.seed for f in run.report.failed] == [1]
    assert run.report.failed[0].error.startswith("RuntimeError: the simulator crashed (at test_bench.py:")
    rows = list(csv.DictReader(open(tmp_path / "results.csv")))
    assert [r["status"] for r in sorted(rows, key=lambda r: r["seed"])] == ["ok", "failed", "ok"]
    assert "random easy seed 1: RuntimeError: the simulator crashed" in (tmp_path / "results.md").read_text()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["bench", "--seeds", "5-1"], "the range 5-1 is empty"),
        (["bench", "--seeds", ""], "use a range like 0-19"),
        (["bench", "--seeds", "0-3,2"], "2 given more than once"),
        (["bench", "--seeds", "0-99999999999"], "more than 1,000,000 seeds"),
        (["bench", "--policies", "mword,mword"], "mword given more than once"),
        (["bench", "--workers", "-1"], "--workers -1"),
        (["bench", "--repeats", "0"], "--repeats 0"),
        (["bench", "--policies", "mword,random", "--baseline", "human"], "--baseline human is not among"),
        (["trial", "--seed", "-1"], "seed -1"),
    ],
)
def test_bad_bench_and_trial_arguments_are_one_line_errors(argv, message, capsys, tmp_path):
    assert main([*argv, *(["--out", str(tmp_path / "out")] if argv[0] == "bench" else [])]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def write_session(folder: Path, coverages, stop_reason=None, max_steps=8, seed=3):
    """A format-1 session as that version's engine wrote it (the outcome in full, or none)."""
    folder.mkdir(parents=True)
    header = {
        "format_version": 1,
        "id": folder.name,
        "policy": "mword",
        "task": "easy",
        "seed": seed,
        "reference_coverage": 0.4,
        "config": {"stop": {"target_relative_coverage": 0.99, "max_steps": max_steps}},
    }
    if stop_reason is not None:
        header["outcome"] = {
            "stop_reason": stop_reason,
            "steps": len(coverages) - 1,
            "reference_coverage": 0.4,
            "initial_coverage": coverages[0],
            "final_coverage": coverages[-1],
            "relative_coverage": coverages[-1] / 0.4,
            "normalized_improvement": None,
            "actors": ["mword"],
            "ended": "2026-12-01T10:00:00.000+00:00",
        }
    (folder / "session.json").write_text(json.dumps(header))
    steps = [
        {"step": k, "coverage": c, "relative_coverage": c / 0.4, "frame": f"frames/{k:04d}.jpg"}
        for k, c in enumerate(coverages)
    ]
    (folder / "steps.jsonl").write_text("".join(json.dumps(s) + "\n" for s in steps))


def test_a_session_is_complete_by_its_outcome_or_else_by_its_stop_rule(tmp_path):
    refused = "mword could not act: the push leaves the workspace"
    write_session(tmp_path / "refused", [0.3, 0.32, 0.35], stop_reason=refused)
    write_session(tmp_path / "old-limit", [0.3, 0.32, 0.35], max_steps=2)  # older session, no outcome
    write_session(tmp_path / "old-flat", [0.3, 0.397])
    write_session(tmp_path / "torn", [0.3, 0.32])
    result = read_result(tmp_path / "refused", "bench")
    assert result.refused and result.reached_step is None and result.steps == 2
    assert result.stop == Stop(StopCode.REFUSED, refused)
    assert read_result(tmp_path / "old-limit", "bench").stop == Stop(
        StopCode.STEP_LIMIT, "2 of 2 steps taken"
    )
    flat = read_result(tmp_path / "old-flat", "bench")
    assert flat.stop.code is StopCode.FLAT and flat.reached_step == 1
    assert [
        is_complete(load_session(tmp_path / n)) for n in ("refused", "old-limit", "old-flat", "torn")
    ] == [True, True, True, False]
    with pytest.raises(SessionError, match="did not finish"):
        read_result(tmp_path / "torn", "bench")
    assert read_result(tmp_path / "torn", "console", require_complete=False).steps == 1


def test_a_rerun_with_another_budget_into_the_same_out_is_refused_before_any_work(tmp_path):
    write_session(tmp_path / "sessions" / "mword-easy-seed3", [0.3, 0.32], max_steps=8)
    write_session(tmp_path / "sessions" / "mword-easy-seed4", [0.3, 0.32], max_steps=1, seed=4)
    with pytest.raises(ConfigError, match="mword-easy-seed3 holds a trial with .* 8"):
        resume(BenchPlan(("mword",), ("easy",), (3,), tmp_path, max_steps=1))
    done, todo = resume(BenchPlan(("mword",), ("easy",), (4, 5), tmp_path, max_steps=1))
    assert [r.seed for r in done] == [4] and [s.seed for s in todo] == [5]


def start_bench(out: Path, seeds: str) -> subprocess.Popen:
    command = [
        sys.executable,
        "-m",
        "app.cli",
        *bench(out, out.parent / "none", "--seeds", seeds, "--workers", "1", "--policies", "random"),
    ]
    return subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, start_new_session=True
    )


def wait_until(condition, what: str, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.1)


def test_a_second_bench_into_a_running_benchs_out_is_refused_naming_it_and_the_first_finishes_whole(
    tmp_path, capsys
):
    out = tmp_path / "bench"
    first = start_bench(out, "0-1")
    lock = out / ".bench.lock"
    wait_until(lambda: lock.is_file() and f"pid {first.pid} on" in lock.read_text(), "the first bench's lock")
    assert main(bench(out, tmp_path / "none", "--seeds", "0-1", "--policies", "random")) == 2
    err = capsys.readouterr().err
    assert f"is in use by the bench running as pid {first.pid} on {socket.gethostname()}" in err
    assert len(err.strip().splitlines()) == 1
    stdout, stderr = first.communicate(timeout=180)
    assert first.returncode == 0, stderr[-2000:]
    summary = json.loads(stdout.strip().splitlines()[-1])
    assert (summary["trials"], summary["failed"]) == (2, 0)  # none of its trials was cleared under it
    assert lock.read_text() == ""  # released: nobody holds it


def test_a_killed_bench_takes_its_workers_with_it_and_a_rerun_takes_over_its_lock(tmp_path, capsys):
    out = tmp_path / "bench"
    driver = start_bench(out, "0-2")
    wait_until(lambda: (out / "results.csv").is_file(), "the first finished trial")
    driver.kill()  # SIGKILL: no handler runs in the driver
    driver.wait(timeout=30)
    assert live_processes_in_group(driver.pid) == []  # no worker goes on writing into --out
    assert f"pid {driver.pid} on" in (out / ".bench.lock").read_text()  # the dead driver's stale lock
    rerun = bench(out, tmp_path / "none", "--seeds", "0-2", "--policies", "random", "--workers", "1")
    assert main(rerun) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (summary["trials"], summary["failed"]) == (3, 0)


def test_a_long_seed_range_parses_in_linear_time():
    """0-100000 took quadratic time (a count per seed); a subprocess bounds a regression's hang."""
    code = "from app.evaluation.bench import parse_seeds; print(len(parse_seeds('0-100000,200000-300000')))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert done.stdout.strip() == "200002", done.stderr[-2000:]


def test_repeats_run_only_stochastic_policies_again_under_distinct_replicates_and_resume(tmp_path, capsys):
    """--repeats 2: random (stochastic) runs seed 0 twice, as replicates 1 and 2 with their own
    random streams; mword (deterministic) once, unlabelled. A rerun finds all three done."""
    argv = bench(tmp_path / "out", tmp_path / "none", "--seeds", "0", "--repeats", "2", "--workers", "2")
    assert main(argv) == 0
    sessions = tmp_path / "out" / "sessions"
    assert sorted(p.name for p in sessions.iterdir()) == [
        "mword-easy-seed0",
        "random-easy-seed0-rep1",
        "random-easy-seed0-rep2",
    ]
    headers = {p.name: load_session(p).header for p in sessions.iterdir()}
    assert [headers[f"random-easy-seed0-rep{r}"].replicate for r in (1, 2)] == [1, 2]
    assert headers["mword-easy-seed0"].replicate is None
    pushes = [load_session(sessions / f"random-easy-seed0-rep{r}").steps[1].pixels for r in (1, 2)]
    assert pushes[0] != pushes[1], "each replicate draws its own pushes"
    assert "ran K = 2 times" in (tmp_path / "out" / "results.md").read_text(encoding="utf-8")
    result = read_result(sessions / "mword-easy-seed0", "bench", 1)
    assert len(result.heights_mm) == len(result.coverages) and None not in result.heights_mm
    capsys.readouterr()
    plan = BenchPlan.parse("mword,random", "easy", "0", tmp_path / "out", 1, "random", None, repeats=2)
    done, todo = resume(plan)
    assert len(done) == 3 and not todo
