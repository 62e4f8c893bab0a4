"""`mword bench --ray`: the same trial function as Ray tasks on a local 2-CPU instance gives the same
results and session files as the local worker processes."""

import csv
import json
from pathlib import Path

import pytest

from app.evaluation.bench import BenchPlan, run_bench
from app.evaluation.runners import LocalRunner, RayRunner

pytest.importorskip("ray")


def rows(out: Path) -> list[dict]:
    found = list(csv.DictReader(open(out / "results.csv", encoding="utf-8")))
    for row in found:
        assert Path(row.pop("session")).parent == out / "sessions"
    return found


def steps_without_timing(folder: Path) -> list[dict]:
    steps = [json.loads(line) for line in (folder / "steps.jsonl").read_text().splitlines()]
    for step in steps:
        for key in ("started", "ended"):
            step.pop(key)
        if step["robot"]:
            step["robot"].pop("duration_s")  # wall-clock time of the push, the only thing that may differ
    return steps


def test_a_ray_bench_matches_the_local_process_bench(tmp_path):
    def plan(out):
        return BenchPlan(("mword", "random"), ("easy",), (0,), tmp_path / out, max_steps=1, baseline="random")

    local = run_bench(plan("local"), LocalRunner(2))
    ray = run_bench(plan("ray"), RayRunner(None, 2))
    assert not local.report.failed and not ray.report.failed and len(ray.report.results) == 2
    assert rows(tmp_path / "ray") == rows(tmp_path / "local")
    for name in ("mword-easy-seed0", "random-easy-seed0"):
        a, b = tmp_path / "local" / "sessions" / name, tmp_path / "ray" / "sessions" / name
        assert steps_without_timing(a) == steps_without_timing(b)
        assert sorted(p.name for p in (b / "frames").iterdir()) == ["0000.jpg", "0001.jpg"]
    table = (tmp_path / "ray" / "results.md").read_text()
    assert table == (tmp_path / "local" / "results.md").read_text()
    assert (tmp_path / "ray" / "coverage.png").is_file()
