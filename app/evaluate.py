"""Batch evaluation (`mword bench`): policies × tasks × seeds in parallel processes, then the
thesis's Table I (results.md), every trial's numbers (results.csv) and coverage per step
(coverage.png). Human sessions recorded in the console join the table when their task and seed
are among the bench's.
"""

from __future__ import annotations

import csv
import os
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from perception.errors import ConfigError

from .session import SessionError, load_session


@dataclass
class TrialResult:
    policy: str
    task: str
    seed: int
    steps: int
    reference_coverage: float
    initial_coverage: float
    final_coverage: float
    relative_coverage: float
    normalized_improvement: float | None
    stop_reason: str
    session: str
    coverages: list[float]


def parse_seeds(text: str) -> list[int]:
    """'0-9' or '0,3,5' or '2'."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            if "-" in part:
                low, high = part.split("-")
                seeds.extend(range(int(low), int(high) + 1))
            else:
                seeds.append(int(part))
    except ValueError:
        raise ConfigError(f"seeds {text!r}: use a range like 0-9 or a list like 0,3,5") from None
    return seeds


def run_trial(policy: str, task: str, seed: int, max_steps: int, out: str) -> TrialResult:
    """One headless trial in this process (the pool's unit of work)."""
    import robot.sim  # noqa: F401  (its package chooses MUJOCO_GL before mujoco loads)

    from robot.sim.rig import open_sim_rig

    from .engine import StopRule, TrialConfig, TrialEngine
    from .policies import PolicyContext, make_policy

    config = TrialConfig(stop=StopRule(max_steps=max_steps))
    with open_sim_rig() as rig:
        engine = TrialEngine(rig, config)
        try:
            engine.start_trial(policy, task, seed, Path(out))
            engine.run_policy(make_policy(policy, PolicyContext(config.mword, seed, rig)))
            summary = engine.summary()
            return result_from_session(Path(out), summary["stop_reason"] or "")
        finally:
            engine.close()


def result_from_session(folder: Path, stop_reason: str = "") -> TrialResult:
    session = load_session(folder)
    header, coverages = session.header, session.coverages
    reference, initial, final = float(header["reference_coverage"]), coverages[0], coverages[-1]
    improvement = (final - initial) / (reference - initial) if reference - initial > 1e-9 else None
    return TrialResult(
        policy=header["policy"], task=header.get("task") or "", seed=int(header.get("seed") or 0),
        steps=len(coverages) - 1, reference_coverage=reference, initial_coverage=initial, final_coverage=final,
        relative_coverage=final / reference, normalized_improvement=improvement, stop_reason=stop_reason,
        session=str(folder), coverages=coverages,
    )


def human_sessions(root: Path, tasks: list[str], seeds: list[int]) -> list[TrialResult]:
    """Console sessions played by a human on one of the bench's task/seed pairs."""
    found = []
    for header in sorted(root.glob("*/session.json")) if root.is_dir() else []:
        try:
            result = result_from_session(header.parent, "recorded in the console")
        except SessionError:
            continue
        if result.policy == "human" and result.task in tasks and result.seed in seeds and result.steps > 0:
            found.append(result)
    return found


def progress(done: int, total: int, label: str) -> None:
    width = 30
    filled = int(width * done / total)
    print(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} {label:40s}", end="", file=sys.stderr, flush=True)
    if done == total:
        print(file=sys.stderr)


def run_bench(policies: list[str], tasks: list[str], seeds: list[int], out: Path, max_steps: int = 8,
              workers: int | None = None, human_root: Path | None = None) -> list[TrialResult]:
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(p, t, s) for p in policies for t in tasks for s in seeds]
    workers = workers or max(1, min(len(jobs), os.cpu_count() or 1))
    results: list[TrialResult] = []
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        futures = {
            pool.submit(run_trial, p, t, s, max_steps, str(out / "sessions" / f"{p}-{t}-seed{s}")): (p, t, s)
            for p, t, s in jobs
        }
        for done, future in enumerate(as_completed(futures), start=1):
            results.append(future.result())
            p, t, s = futures[future]
            progress(done, len(jobs), f"{p} {t} seed {s}")
    if human_root is not None:
        results.extend(human_sessions(human_root, tasks, seeds))
    results.sort(key=lambda r: (r.policy, r.task, r.seed))
    write_csv(results, out / "results.csv")
    (out / "results.md").write_text(table_markdown(results, tasks), encoding="utf-8")
    plot_coverage(results, tasks, out / "coverage.png", max_steps)
    return results


def write_csv(results: list[TrialResult], path: Path) -> None:
    fields = [f for f in asdict(results[0]) if f != "coverages"] + ["coverages"]
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields)
        writer.writeheader()
        for result in results:
            row = asdict(result)
            row["coverages"] = " ".join(f"{c:.5f}" for c in result.coverages)
            writer.writerow(row)


def _mean_std(values: list[float]) -> str:
    if not values:
        return "–"
    return f"{np.mean(values):.3f} ± {np.std(values):.3f}"


def table_markdown(results: list[TrialResult], tasks: list[str]) -> str:
    """Table I of the thesis (steps, final coverage per task) plus relative coverage and
    normalized improvement; mean ± standard deviation over seeds, n trials per cell."""
    policies = sorted({r.policy for r in results})
    header = "| Method | " + " | ".join(
        f"{t.capitalize()} steps | {t.capitalize()} final coverage | {t.capitalize()} rC | {t.capitalize()} norm. improvement"
        for t in tasks) + " |"
    lines = [
        "# Results (shaped like the thesis's Table I)", "",
        "Mean ± standard deviation over seeds; rC = final coverage / flat-reference coverage; normalized "
        "improvement = (c − c0) / (c_flat − c0).", "",
        header, "|---" * (1 + 4 * len(tasks)) + "|",
    ]
    for policy in policies:
        cells = []
        for task in tasks:
            rows = [r for r in results if r.policy == policy and r.task == task]
            improvements = [r.normalized_improvement for r in rows if r.normalized_improvement is not None]
            cells += [_mean_std([float(r.steps) for r in rows]), _mean_std([r.final_coverage for r in rows]),
                      _mean_std([r.relative_coverage for r in rows]), _mean_std(improvements)]
        count = len([r for r in results if r.policy == policy])
        lines.append(f"| {policy} (n={count}) | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot_coverage(results: list[TrialResult], tasks: list[str], path: Path, max_steps: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, len(tasks), figsize=(5.5 * len(tasks), 4), squeeze=False)
    for axis, task in zip(axes[0], tasks):
        for policy in sorted({r.policy for r in results}):
            runs = [np.array(r.coverages) / r.reference_coverage for r in results if r.policy == policy and r.task == task]
            if not runs:
                continue
            length = max(len(run) for run in runs)
            padded = np.array([np.pad(run, (0, length - len(run)), mode="edge") for run in runs])  # stopped = stays
            steps = np.arange(length)
            mean, spread = padded.mean(axis=0), padded.std(axis=0)
            axis.plot(steps, mean, marker="o", label=f"{policy} (n={len(runs)})")
            axis.fill_between(steps, mean - spread, mean + spread, alpha=0.2)
        axis.set(title=f"{task} task", xlabel="step", ylabel="relative coverage", xlim=(0, max_steps))
        axis.grid(alpha=0.3)
        axis.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
