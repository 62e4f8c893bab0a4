"""`mword bench`: a short run produces results.csv, results.md (Table I) and coverage.png."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np

from app.actions import PixelAction
from app.engine import TrialEngine
from robot.sim.rig import open_sim_rig

ROOT = Path(__file__).resolve().parents[1]


def record_human_session(root: Path) -> None:
    with open_sim_rig() as rig:
        engine = TrialEngine(rig, sessions_root=root)
        try:
            engine.start_trial("human", "easy", 0)
            result = engine.last.result
            engine.execute(PixelAction.from_clicks(result.operation_point, result.stretch_end, engine.config.stretch_px))
        finally:
            engine.close()


def test_a_short_bench_writes_table_csv_and_plot_and_mword_beats_random(tmp_path):
    humans = tmp_path / "sessions"
    record_human_session(humans)
    out = tmp_path / "bench"
    run = subprocess.run(
        [sys.executable, "-m", "app.cli", "bench", "--policies", "mword,random", "--tasks", "easy,hard",
         "--seeds", "0-1", "--max-steps", "4", "--out", str(out), "--sessions", str(humans)],
        capture_output=True, text=True, cwd=ROOT, timeout=900,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    files = json.loads(run.stdout.strip().splitlines()[-1])
    assert files["trials"] == 9  # 2 policies × 2 tasks × 2 seeds, plus the human session

    rows = list(csv.DictReader(open(out / "results.csv")))
    assert {(r["policy"], r["task"]) for r in rows} >= {("mword", "easy"), ("random", "hard"), ("human", "easy")}
    for row in rows:
        steps, final = int(row["steps"]), float(row["final_coverage"])
        assert 0 < final < 1 and 0 < float(row["relative_coverage"]) < 1.2
        assert 0 <= steps <= 4
        assert len(row["coverages"].split()) == steps + 1
        assert Path(row["session"]).is_dir()

    def mean_rc(policy):
        return np.mean([float(r["relative_coverage"]) for r in rows if r["policy"] == policy])

    assert mean_rc("mword") > mean_rc("random"), (mean_rc("mword"), mean_rc("random"))

    table = (out / "results.md").read_text()
    for text in ["| Method |", "Easy steps", "Easy final coverage", "Hard rC", "mword (n=4)", "random (n=4)", "human (n=1)"]:
        assert text in table
    plot = cv2.imread(str(out / "coverage.png"))
    assert plot is not None and plot.shape[1] > 600 and plot.std() > 10
