"""`mword report`: the thesis's Table I from any sessions — sim or robot, console or bench.

One row per arm (its condition, else its policy) and setting (the task; on hardware task · cloth),
per participant where an arm's sessions name more than one, and pooled; every replicate counts.
Beside our rows stand the published ones (Qiu 2022, Table I, "Real Robot Experiment Results",
each the mean of three runs on the real robot; the hard task's steps are not given there). Human
arms are compared with each policy where the design pairs them (`analysis.pair_arms`). Sessions
that could not be counted are listed, one line each (`collect.collect_sessions`).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from ..policies import HUMAN
from .analysis import format_p, method_label, pair_arms, summarize
from .collect import Collected
from .report import Skipped, fmt_ci, fmt_estimate, fmt_num
from .results import TrialResult
from .stats import paired_difference

# Qiu 2022, Table I: (arm, task) → (steps, final coverage); None where the thesis gives no number.
PUBLISHED: dict[tuple[str, str], tuple[float | None, float]] = {
    ("mword", "easy"): (5.33, 0.335),
    ("human", "easy"): (4.33, 0.332),
    ("mword", "hard"): (None, 0.286),
    ("human", "hard"): (None, 0.297),
}
POOLED = "all"
TRIAL_FIELDS = (
    "counted",
    "arm",
    "policy",
    "condition",
    "participant",
    "task",
    "seed",
    "cloth",
    "replicate",
    "pair_id",
    "steps",
    "initial_coverage",
    "final_coverage",
    "relative_coverage",
    "reached_step",
    "stop",
    "stop_detail",
    "session",
)


@dataclass(frozen=True)
class Row:
    arm: str
    participant: str  # a participant's label, or POOLED
    setting: str
    trials: tuple[TrialResult, ...]


def _participant(result: TrialResult) -> str:
    return result.participant or "–"


def _arm_order(arm: str) -> tuple[bool, str]:
    return (arm.startswith(HUMAN), arm)


def rows(results: Sequence[TrialResult]) -> list[Row]:
    """Per arm and setting: one row per participant when the arm's trials name more than one, then
    the pooled row (the only one otherwise)."""
    found = []
    arms = sorted({method_label(r) for r in results}, key=_arm_order)
    for arm in arms:
        for setting in sorted({r.setting for r in results if method_label(r) == arm}):
            trials = tuple(r for r in results if method_label(r) == arm and r.setting == setting)
            people = sorted({_participant(r) for r in trials})
            if len(people) > 1:
                for person in people:
                    mine = tuple(r for r in trials if _participant(r) == person)
                    found.append(Row(arm, person, setting, mine))
            found.append(Row(arm, POOLED if len(people) > 1 else people[0], setting, trials))
    return found


def _published(arm: str, setting: str) -> str:
    task = setting.split(" · ")[0]
    base = arm.removesuffix(" (console)")
    published = PUBLISHED.get((base, task))
    if published is None:
        return ""
    steps, coverage = published
    return f"{'–' if steps is None else f'{steps:.2f}'} / {coverage:.3f}"


@dataclass(frozen=True)
class PairedRow:
    setting: str
    participant: str
    policy: str
    human: str
    pairs: tuple[tuple[TrialResult, TrialResult], ...]  # (policy arm, human arm)


def paired_rows(results: Sequence[TrialResult]) -> list[PairedRow]:
    """Each policy against each human arm on each setting where trials pair: pooled, and per
    participant when the human arm's trials name more than one."""
    found = []
    humans = sorted({method_label(r) for r in results if r.policy == HUMAN})
    policies = sorted({r.policy for r in results if r.policy != HUMAN})
    for setting in sorted({r.setting for r in results}):
        for human in humans:
            mine = [
                r for r in results if r.policy == HUMAN and method_label(r) == human and r.setting == setting
            ]
            people = sorted({_participant(r) for r in mine})
            groups = [(person, [r for r in mine if _participant(r) == person]) for person in people]
            if len(people) > 1:
                groups.append((POOLED, mine))
            for policy in policies:
                partners = [r for r in results if r.policy == policy and r.setting == setting]
                for person, group in groups:
                    pairs = pair_arms(group, partners)
                    if pairs:
                        found.append(PairedRow(setting, person, policy, human, tuple(pairs)))
    return found


def _difference_row(row: PairedRow) -> str:
    rc = paired_difference(
        [a.relative_coverage for a, _ in row.pairs], [h.relative_coverage for _, h in row.pairs]
    )
    steps = paired_difference([float(a.steps) for a, _ in row.pairs], [float(h.steps) for _, h in row.pairs])
    return (
        f"| {row.setting} | {row.participant} | {row.policy} − {row.human} | {rc.n} | "
        f"{rc.difference.mean:+.3f}{fmt_ci(rc.difference.ci)} | {rc.wins} / {rc.ties} / {rc.losses} | "
        f"{format_p(rc.p_value)} | {steps.difference.mean:+.2f}{fmt_ci(steps.difference.ci)} |"
    )


def table_markdown(collected: Collected, roots: Sequence[Path]) -> str:
    results = collected.results
    lines = [
        "# Table I from sessions",
        "",
        f"From {', '.join(str(r) for r in roots)}: {len(results)} trial(s) counted, "
        f"{len(collected.incomplete)} incomplete, {len(collected.skipped)} skipped. Every session "
        "counts once (replicates are all kept). Steps: pushes taken; final coverage: cloth pixels / image "
        "pixels at the last step (the thesis's column); rC = final / flat-reference coverage; success: rC "
        "above the session's recorded target (the thesis's 0.99 by default). Intervals: 95 % bootstrap "
        "(BCa) of the mean, Wilson for the success rate; none with fewer than two trials.",
        "",
        "The last column is the published Table I (Qiu 2022, real robot, each the mean of three runs; "
        "WORD is mWORD's row, and the thesis gives no step count for the hard task). Its final coverage "
        "depends on how much of the image that cloth filled, so set it beside ours, not against it.",
        "",
        "| Arm | Participant | Task | n | steps [95 % CI] | final coverage [95 % CI] | rC [95 % CI] | "
        "success [Wilson 95 %] | Qiu 2022 Table I: steps / final coverage |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows(results):
        budget = max(r.steps for r in row.trials)
        cell = summarize(row.trials, row.arm, row.setting, budget)
        assert cell is not None
        success = cell.success
        lines.append(
            f"| {row.arm} | {row.participant} | {row.setting} | {cell.n} | "
            f"{fmt_num(cell.steps.mean, 2)}{fmt_ci(cell.steps.ci)} | {fmt_num(cell.final_coverage.mean, 4)}"
            f"{fmt_ci(cell.final_coverage.ci)} | {fmt_estimate(cell.relative_coverage)} | "
            f"{success.successes}/{success.n}{fmt_ci(success.ci)} | {_published(row.arm, row.setting)} |"
        )
    published = [
        f"| {'WORD (mWORD)' if arm == 'mword' else 'Human'} | {task} | "
        f"{'–' if steps is None else f'{steps:.2f}'} | {coverage:.3f} |"
        for (arm, task), (steps, coverage) in PUBLISHED.items()
    ]
    lines += [
        "",
        "## Published: Qiu 2022, Table I (real robot, mean of three runs)",
        "",
        "| Method | Task | steps | final coverage |",
        "|---|---|---|---|",
        *published,
    ]
    paired = paired_rows(results)
    lines += [
        "",
        "## Paired: policy − human, trial by trial from the same start",
        "",
        "A human trial pairs with the other arm of its side-by-side pair, else with a policy trial from "
        "the same start: the same task and seed in sim (the seeded state is restored), the same task, "
        "cloth and replicate on hardware; the same participant's first. Wilcoxon signed-rank, two-sided.",
        "",
    ]
    if paired:
        lines += [
            "| Task | Participant | a − b | pairs | rC difference [95 % CI] | wins / ties / losses | "
            "Wilcoxon p | steps difference [95 % CI] |",
            "|---|---|---|---|---|---|---|---|",
            *(_difference_row(row) for row in paired),
        ]
    else:
        lines.append("No human trial pairs with a policy trial here.")
    if collected.incomplete:
        lines += ["", f"## Incomplete sessions ({len(collected.incomplete)}; listed, not counted)", ""]
        lines += [
            f"- {r.session}: {method_label(r)}, participant {_participant(r)}, {r.setting}, "
            f"{r.steps} step(s), {r.stop}"
            for r in collected.incomplete
        ]
    if collected.skipped:
        lines += ["", f"## Skipped sessions ({len(collected.skipped)})", ""]
        lines += [f"- {s.session}: {s.reason}" for s in collected.skipped]
    return "\n".join(lines) + "\n"


def _trial_row(result: TrialResult, counted: str) -> dict[str, object]:
    def number(value: float | None) -> str:
        return "" if value is None or not math.isfinite(value) else repr(value)

    return {
        "counted": counted,
        "arm": method_label(result),
        "policy": result.policy,
        "condition": result.condition or "",
        "participant": result.participant or "",
        "task": result.task,
        "seed": "" if result.seed is None else result.seed,
        "cloth": result.cloth or "",
        "replicate": "" if result.replicate is None else result.replicate,
        "pair_id": result.pair_id or "",
        "steps": result.steps,
        "initial_coverage": number(result.initial_coverage),
        "final_coverage": number(result.final_coverage),
        "relative_coverage": number(result.relative_coverage),
        "reached_step": "" if result.reached_step is None else result.reached_step,
        "stop": result.stop.code,
        "stop_detail": result.stop.detail,
        "session": result.session,
    }


def write_table(collected: Collected, roots: Sequence[Path], out: Path) -> tuple[Path, Path]:
    """table1.md and trials.csv (one row per counted or incomplete trial) in `out`."""
    out.mkdir(parents=True, exist_ok=True)
    table, trials = out / "table1.md", out / "trials.csv"
    temporary = out / ".table1.md.tmp"
    temporary.write_text(table_markdown(collected, roots), encoding="utf-8")
    temporary.replace(table)
    temporary = out / ".trials.csv.tmp"
    with open(temporary, "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=TRIAL_FIELDS)
        writer.writeheader()
        for result in collected.results:
            writer.writerow(_trial_row(result, "yes"))
        for result in collected.incomplete:
            writer.writerow(_trial_row(result, "incomplete"))
    temporary.replace(trials)
    return table, trials


def skipped_lines(skipped: Sequence[Skipped]) -> list[str]:
    return [f"skipped {s.session}: {s.reason}" for s in skipped]
