"""The bench's files: results.csv (one row per trial), results.md (Table I plus intervals and paired
tests) and coverage.png (mean rC and wrinkle height per step with CI bands, and the reached-by-step
curve).

The markdown is computed from the same TrialResult objects the CSV rows are written from, so its
numbers are the CSV's, rounded.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..policies import HUMAN
from .analysis import (
    ABLATIONS,
    MWORD,
    SIGNIFICANCE,
    CellSummary,
    Comparison,
    comparisons,
    format_p,
    method_label,
    summarize,
    trial_order,
)
from .results import TrialResult
from .seeds import seed_set
from .stats import Estimate, Interval, mean_ci, time_to_criterion

CSV_FIELDS = (
    "source",
    "policy",
    "task",
    "seed",
    "status",
    "steps",
    "reference_coverage",
    "initial_coverage",
    "final_coverage",
    "relative_coverage",
    "normalized_improvement",
    "reached_step",
    "refused",
    "stop_reason",  # the stop code (app.records.StopCode)
    "stop_detail",
    "pair_id",
    "pair_arm",
    "session",
    "coverages",
    "final_height_rms_mm",
)


@dataclass(frozen=True)
class FailedTrial:
    policy: str
    task: str
    seed: int
    error: str
    session: str


@dataclass(frozen=True)
class Skipped:
    session: str
    reason: str


@dataclass(frozen=True)
class BenchReport:
    """Everything the three files show; rewritten whole as trials finish."""

    policies: tuple[str, ...]
    tasks: tuple[str, ...]
    seeds: tuple[int, ...]
    max_steps: int
    target: float
    baseline: str
    results: tuple[TrialResult, ...]
    failed: tuple[FailedTrial, ...] = ()
    skipped: tuple[Skipped, ...] = ()
    pending: int = 0  # trials not (yet) run: still queued, or cancelled by Ctrl-C
    repeats: int = 1  # runs of each stochastic policy per task and seed (--repeats)

    @property
    def methods(self) -> list[str]:
        order = {p: i for i, p in enumerate(self.policies)}
        labels = {method_label(r) for r in self.results}
        return sorted(labels, key=lambda m: (m == HUMAN, order.get(m, len(order)), m))


def write_csv(report: BenchReport, path: Path) -> None:
    temporary = path.with_name(f".{path.name}.tmp")
    with open(temporary, "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=CSV_FIELDS)
        writer.writeheader()
        for r in sorted(report.results, key=lambda r: (r.source, r.policy, r.task, r.seed, r.session)):
            writer.writerow(
                {
                    "source": r.source,
                    "policy": r.policy,
                    "task": r.task,
                    "seed": r.seed,
                    "status": "ok",
                    "steps": r.steps,
                    "reference_coverage": repr(r.reference_coverage),
                    "initial_coverage": repr(r.initial_coverage),
                    "final_coverage": repr(r.final_coverage),
                    "relative_coverage": repr(r.relative_coverage),
                    "normalized_improvement": ""
                    if r.normalized_improvement is None
                    else repr(r.normalized_improvement),
                    "reached_step": "" if r.reached_step is None else r.reached_step,
                    "refused": int(r.refused),
                    "stop_reason": r.stop.code,
                    "stop_detail": r.stop.detail,
                    "pair_id": r.pair_id or "",
                    "pair_arm": r.pair_arm or "",
                    "session": r.session,
                    "coverages": " ".join(repr(c) for c in r.coverages),
                    "final_height_rms_mm": ""
                    if r.final_height_rms_mm is None
                    else repr(r.final_height_rms_mm),
                }
            )
        for f in report.failed:
            writer.writerow(
                {
                    "source": "bench",
                    "policy": f.policy,
                    "task": f.task,
                    "seed": f.seed,
                    "status": "failed",
                    "stop_detail": f"failed: {f.error}",
                    "session": f.session,
                }
            )
    temporary.replace(path)


def fmt_num(value: float, digits: int = 3) -> str:
    return "–" if not math.isfinite(value) else f"{value:.{digits}f}"


def fmt_ci(interval: Interval) -> str:
    return "" if not math.isfinite(interval.low) else f" [{interval.low:.3f}, {interval.high:.3f}]"


def fmt_estimate(estimate: Estimate) -> str:
    return fmt_num(estimate.mean) + fmt_ci(estimate.ci)


def _cells(cell: CellSummary | None, budget: int) -> list[str]:
    if cell is None:
        return ["–"] * 7
    ttc = cell.to_criterion
    return [
        fmt_num(cell.steps.mean, 2),
        fmt_num(cell.final_coverage.mean, 4),
        fmt_estimate(cell.relative_coverage),
        f"{cell.success.successes}/{cell.success.n}{fmt_ci(cell.success.ci)}",
        fmt_estimate(cell.normalized_improvement),
        str(ttc.median) if ttc.median is not None else f"> {budget}",
        str(cell.refused),
    ]


def table_markdown(report: BenchReport) -> str:
    budget, target = report.max_steps, report.target
    summaries = {
        (m, t): summarize(report.results, m, t, budget) for m in report.methods for t in report.tasks
    }
    columns = [
        "steps",
        "final coverage",
        "rC [95 % CI]",
        f"success rC > {target} [Wilson 95 %]",
        "norm. improvement [95 % CI]",
        "median steps to criterion",
        "refused",
    ]
    seeds = _seed_text(report.seeds)
    lines = [
        "# Results (shaped like the thesis's Table I)",
        "",
        "**Paired design:** every policy runs from the identical initial state per task and seed (the "
        "seeded simulated state is restored for each trial), so methods are compared seed by seed. "
        f"Seeds {seeds} ({len(report.seeds)} per task) — {seed_set(report.seeds)} —, at most {budget} "
        f"steps, criterion rC > {target}. {_repeats_text(report)}"
        "Human sessions recorded in the console join by task and seed, every one of them (each pairs with "
        "the other arm of its side-by-side pair, else the bench's trial on its seed), scored over the "
        f"same {budget}-step budget; incomplete ones are listed, not counted.",
        "",
        "n: trials per task; rC = final coverage / flat-reference coverage; normalized improvement = "
        "(c − c0) / (c_flat − c0); intervals: 95 % bootstrap (BCa) of the mean, Wilson for the success "
        "rate. Median steps to criterion from the Kaplan–Meier curve below ('> N': fewer than half reach "
        "it). 'refused': trials ended because the policy had no push the safety checks would execute.",
        "",
        "| Method | " + " | ".join(f"{t.capitalize()} {c}" for t in report.tasks for c in columns) + " |",
        "|---" * (1 + len(columns) * len(report.tasks)) + "|",
    ]
    for method in report.methods:
        n = ", ".join(str(cell.n if (cell := summaries[method, t]) else 0) for t in report.tasks)
        cells = [c for t in report.tasks for c in _cells(summaries[method, t], budget)]
        lines.append(f"| {method} (n={n}) | " + " | ".join(cells) + " |")
    lines += [
        "",
        "## Reached the criterion by step k (Kaplan–Meier)",
        "",
        "A trial its policy ended — nothing executable left (refused) or the budget spent — counts as "
        "not reaching the criterion at any step of the budget; only trials cut short from outside "
        "(e-stop, fault, operator, shutdown) are censored where they stopped.",
        "",
        "| Method | Task | " + " | ".join(f"k={k}" for k in range(budget + 1)) + " |",
        "|---" * (budget + 3) + "|",
    ]
    for (method, task), cell in summaries.items():
        if cell is not None:
            curve = " | ".join(f"{v:.2f}" for v in cell.to_criterion.reached_by)
            lines.append(f"| {method} | {task} | {curve} |")
    failed = [(f.policy, f.task, f.seed) for f in report.failed]
    found = comparisons(report.results, report.policies, report.tasks, report.baseline, failed)
    lines[2:2] = _headline(found, report.baseline)
    lines += [
        "",
        f"## Paired comparisons (per seed; baseline {report.baseline}): final rC, and final wrinkle "
        "height where the camera gave depth (RMS height of the cloth's top surface above a flat "
        "cloth, mm: lower is flatter; coverage cannot see wrinkles inside the outline, the height can)",
        "",
        f"A verdict says one method beats another only when the 95 % bootstrap CI of the mean difference "
        f"excludes 0 and the Wilcoxon signed-rank p, Holm-adjusted over the {len(found)} comparisons "
        f"below, is < {SIGNIFICANCE} (two-sided, ties dropped); with n untied seeds the smallest "
        "possible p is 2/2ⁿ (0.125 at 4 seeds, 0.002 at 10). Seeds where an arm's trial failed are "
        "named in the last column, never silently dropped.",
        "",
    ]
    if found:
        lines += [
            "| Task | measure | a better than b by | pairs | mean difference [95 % CI] "
            "| wins / ties / losses | Wilcoxon p | Holm p | unpaired (failed) |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        lines += [_comparison_row(c) for c in found]
        lines += ["", "**Verdicts**", ""] + [f"- {c.verdict()}" for c in found]
    else:
        lines.append("No two methods share a task and seed yet.")
    if report.failed:
        lines += [
            "",
            f"## Failed trials ({len(report.failed)}; named in the comparisons above, rerun by the "
            "next bench with this --out)",
            "",
        ] + [f"- {f.policy} {f.task} seed {f.seed}: {f.error}" for f in report.failed]
    if report.skipped:
        lines += ["", f"## Skipped human sessions ({len(report.skipped)})", ""]
        lines += [f"- {s.session}: {s.reason}" for s in report.skipped]
    if report.pending:
        lines += [
            "",
            f"**Incomplete:** {report.pending} trial(s) not run yet; rerun with the same --out to finish.",
        ]
    return "\n".join(lines) + "\n"


def _headline(found: Sequence[Comparison], baseline: str) -> list[str]:
    """What a lab asks first: does mWORD's detection beat the strongest image-only baseline, and
    does each part of it (the Gabor direction, the project's changes) help? Verdicts as below."""
    asked = [(MWORD, baseline, f"mWORD against {baseline}")]
    asked += [
        (MWORD, ablation, f"mWORD against {ablation}, which takes away {what}")
        for ablation, what in ABLATIONS.items()
    ]
    lines = []
    for a, b, question in asked:
        for comparison in (c for c in found if (c.a, c.b) == (a, b)):
            lines.append(f"- **{question}** ({comparison.task}) {comparison.verdict()}")
    return ["## Headline", "", *lines, ""] if lines else []


def _comparison_row(c: Comparison) -> str:
    d = c.difference
    return (
        f"| {c.task} | {c.metric.name} ({c.metric.unit}) | {c.metric.improvement_label(c.a, c.b)} | {d.n} | "
        f"{d.difference.mean:+.3f}{fmt_ci(d.difference.ci)} | "
        f"{d.wins} / {d.ties} / {d.losses} | {format_p(d.p_value)} | {format_p(c.p)} | "
        f"{'; '.join(c.failed) or '–'} |"
    )


def _repeats_text(report: BenchReport) -> str:
    from ..policies import policy_factory

    stochastic = [p for p in report.policies if policy_factory(p).stochastic]
    if report.repeats == 1 or not stochastic:
        return f"Every policy ran once per task and seed (K = {report.repeats}). "
    return (
        f"The stochastic policies ({', '.join(stochastic)}) ran K = {report.repeats} times per task and "
        f"seed (replicates 1–{report.repeats}, each its own random stream), the others once; the "
        "paired comparisons pair on each seed's mean over its replicates, the table counts every run. "
    )


def _seed_text(seeds: Sequence[int]) -> str:
    if seeds and list(seeds) == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"{seeds[0]}–{seeds[-1]}"
    return ", ".join(map(str, seeds))


def _per_step(values: Sequence[Sequence[float] | np.ndarray], budget: int) -> np.ndarray:
    """(trials, budget + 1): each trial's values per step, a trial that stopped keeping its last."""
    width = budget + 1
    padded = [np.pad(np.array(v[:width]), (0, width - min(len(v), width)), mode="edge") for v in values]
    return np.array(padded)


def _band(axis: Any, steps: np.ndarray, runs: np.ndarray, label: str, color: Any = None) -> Any:
    """Mean per step with its 95 % bootstrap band; returns the line's colour."""
    per_step = [mean_ci(runs[:, k]) for k in steps]
    (line,) = axis.plot(steps, [e.mean for e in per_step], marker="o", label=label, color=color)
    if len(runs) > 1:
        low, high = [e.ci.low for e in per_step], [e.ci.high for e in per_step]
        axis.fill_between(steps, low, high, color=line.get_color(), alpha=0.2)
    return line.get_color()


def plot_coverage(report: BenchReport, path: Path) -> None:
    """Top: mean rC per step with its 95 % bootstrap band (a trial that stopped keeps its last
    value). Middle: the mean wrinkle height per step, the same way, over the trials whose camera
    gave depth at every step (coverage cannot see wrinkles inside the outline; the height can).
    Bottom: the Kaplan–Meier fraction that has met the criterion by each step."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    budget, tasks = report.max_steps, report.tasks
    figure, axes = plt.subplots(3, len(tasks), figsize=(5.5 * len(tasks), 11), squeeze=False, sharex=True)
    steps = np.arange(budget + 1)
    for column, task in enumerate(tasks):
        top, middle, bottom = axes[0][column], axes[1][column], axes[2][column]
        for method in report.methods:
            rows = sorted(
                (r for r in report.results if method_label(r) == method and r.task == task), key=trial_order
            )
            if not rows:
                continue
            relative = _per_step([np.array(r.coverages) / r.reference_coverage for r in rows], budget)
            color = _band(top, steps, relative, f"{method} (n={len(rows)})")
            measured = [r.heights_mm for r in rows if r.heights_mm and None not in r.heights_mm]
            if measured:
                heights = _per_step([[float(h or 0.0) for h in m] for m in measured], budget)
                _band(middle, steps, heights, f"{method} (n={len(measured)})", color)
            curve = time_to_criterion(
                [r.reached_step for r in rows], [r.followed_until(budget) for r in rows], budget
            ).reached_by
            bottom.step(steps, curve, where="post", color=color, label=method)
        top.axhline(report.target, color="grey", linestyle="--", linewidth=0.8)
        top.set(title=f"{task} task", ylabel="relative coverage (mean, 95 % CI)")
        middle.set(ylabel="wrinkle height, RMS mm (mean, 95 % CI)")
        if not middle.lines:
            middle.text(0.5, 0.5, "no depth: height not measured", ha="center", transform=middle.transAxes)
        bottom.set(
            xlabel="step",
            ylabel=f"reached rC > {report.target} by step",
            ylim=(-0.02, 1.02),
            xlim=(0, budget),
        )
        for axis in (top, middle, bottom):
            axis.xaxis.set_major_locator(MaxNLocator(integer=True))
            axis.grid(alpha=0.3)
            if axis.lines:
                axis.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def write_reports(report: BenchReport, out: Path, plot: bool = True) -> None:
    write_csv(report, out / "results.csv")
    temporary = out / ".results.md.tmp"
    temporary.write_text(table_markdown(report), encoding="utf-8")
    temporary.replace(out / "results.md")
    if plot and report.results:
        plot_coverage(report, out / "coverage.png")
