import json
import subprocess
import sys
from pathlib import Path

from app.session import load_session

ROOT = Path(__file__).resolve().parents[1]


def test_mword_trial_runs_headless_and_prints_the_summary_last(tmp_path):
    out = tmp_path / "trial"
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "app.cli",
            "trial",
            "--backend",
            "sim",
            "--policy",
            "mword",
            "--task",
            "easy",
            "--seed",
            "0",
            "--max-steps",
            "2",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    summary = json.loads(run.stdout.strip().splitlines()[-1])
    assert set(summary) >= {
        "session",
        "steps",
        "reference_coverage",
        "initial_coverage",
        "final_coverage",
        "relative_coverage",
    }
    assert summary["session"] == str(out)
    assert 1 <= summary["steps"] <= 2
    session = load_session(out)
    assert len(session.steps) == summary["steps"] + 1
    assert session.coverages[-1] == summary["final_coverage"]
    assert summary["relative_coverage"] == summary["final_coverage"] / summary["reference_coverage"]
    assert summary["final_coverage"] > summary["initial_coverage"]
