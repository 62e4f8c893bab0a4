"""From trial results to the bench's findings: a summary per method and task, and paired comparisons.

The unit of pairing is the seed: every bench policy starts from the identical initial state for a
task and seed, so a − b is measured seed by seed. Every human trial pairs with a policy's (see
`pair_arms`): through a side-by-side pair recorded in the console when there is one (both arms on
the same state there), else with a trial from the same start — the same task and seed in sim, the
same task, cloth and replicate on hardware.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from ..policies import HUMAN
from .results import TrialResult
from .stats import (
    Estimate,
    PairedDifference,
    Proportion,
    TimeToCriterion,
    mean_ci,
    paired_difference,
    success_rate,
    time_to_criterion,
)

# A verdict needs the bootstrap interval to exclude 0 *and* the signed-rank test to agree: with few
# seeds the bootstrap interval is too narrow (4/4 wins cannot reach p < 0.05 in a signed-rank test).
SIGNIFICANCE = 0.05


def method_label(result: TrialResult) -> str:
    """How a result's arm is named in the tables: its condition (`human`, `human-assisted`, ...)
    where one was recorded, else its policy; console arms other than the human's are marked."""
    name = result.condition or result.policy
    if result.source == "console" and result.policy != HUMAN:
        return f"{name} (console)"
    return name


@dataclass(frozen=True)
class CellSummary:
    method: str
    task: str
    n: int
    steps: Estimate  # steps taken (the thesis's column; read with the censored median beside it)
    final_coverage: Estimate
    relative_coverage: Estimate
    success: Proportion
    normalized_improvement: Estimate
    to_criterion: TimeToCriterion
    refused: int


def trial_order(result: TrialResult) -> tuple[int, str]:
    """Seed order: the bootstrap resamples by position, so the order trials finished in (which differs
    between worker processes and Ray) must not reach it."""
    return (-1 if result.seed is None else result.seed), result.session


def summarize(results: Sequence[TrialResult], method: str, task: str, budget: int) -> CellSummary | None:
    """The trials of arm `method` on `task` (a `TrialResult.setting`: on hardware, task · cloth)."""
    rows = sorted((r for r in results if method_label(r) == method and r.setting == task), key=trial_order)
    if not rows:
        return None
    return CellSummary(
        method=method,
        task=task,
        n=len(rows),
        steps=mean_ci([r.steps for r in rows]),
        final_coverage=mean_ci([r.final_coverage for r in rows]),
        relative_coverage=mean_ci([r.relative_coverage for r in rows]),
        success=success_rate(sum(r.reached_step is not None for r in rows), len(rows)),
        normalized_improvement=mean_ci(
            [r.normalized_improvement for r in rows if r.normalized_improvement is not None]
        ),
        to_criterion=time_to_criterion([r.reached_step for r in rows], [r.steps for r in rows], budget),
        refused=sum(r.refused for r in rows),
    )


@dataclass(frozen=True)
class Comparison:
    a: str
    b: str
    task: str
    seeds: tuple[int | None, ...]  # of the pairs, in order (a seed repeats when it was replicated)
    difference: PairedDifference  # of final relative coverage, a − b

    def verdict(self) -> str:
        d = self.difference
        where = f"{self.a} vs {self.b} on {self.task}"
        if d.n < 2:
            return f"{where}: {d.n} paired seed(s), too few to say."
        ci, mean = d.difference.ci, d.difference.mean
        clear = d.p_value < SIGNIFICANCE  # and the interval excludes 0: both, or it is not clear
        if clear and ci.low > 0:
            verb = f"{self.a} beats {self.b}"
        elif clear and ci.high < 0:
            verb = f"{self.a} does worse than {self.b}"
        else:
            verb = f"{self.a} does not clearly beat {self.b}"
        return (
            f"{verb} on {self.task}: {mean:+.3f} rC, 95 % CI [{ci.low:.3f}, {ci.high:.3f}], "
            f"better on {d.wins}/{d.n} seeds (ties {d.ties}), Wilcoxon {format_p(d.p_value)}."
        )


def format_p(p: float) -> str:
    return "p < 0.0001" if p < 1e-4 else f"p = {p:.4f}"


def _bench(results: Sequence[TrialResult], policy: str, task: str) -> dict[int, TrialResult]:
    return {
        r.seed: r
        for r in results
        if r.source == "bench" and r.policy == policy and r.task == task and r.seed is not None
    }


def _same_start(a: TrialResult, b: TrialResult) -> bool:
    """Both trials began from the same state by the design: the same task and seed (sim) or cloth
    (hardware), and the same replicate."""
    return (a.task, a.seed, a.cloth, a.replicate) == (b.task, b.seed, b.cloth, b.replicate)


def pair_arms(
    humans: Sequence[TrialResult], partners: Sequence[TrialResult]
) -> list[tuple[TrialResult, TrialResult]]:
    """(partner, human) for every human trial that has a partner; every human trial counts (repeats
    of a seed are each paired, none overwrites another). The partner is, in this order: the other
    arm of its side-by-side pair (`pair_id`); a trial from the same start (`_same_start`); in sim,
    any trial on the same task and seed (the seeded state does not depend on the replicate). Among
    several, the same participant's, then a console arm's, then the first by session path."""
    pairs = []
    for human in sorted(humans, key=lambda r: r.session):
        partner = None
        if human.pair_id is not None:
            partner = next((p for p in partners if p.pair_id == human.pair_id), None)
        if partner is None:
            candidates = [p for p in partners if _same_start(p, human)]
            if not candidates and human.seed is not None:
                candidates = [p for p in partners if (p.task, p.seed) == (human.task, human.seed)]
            ranked = sorted(
                candidates,
                key=lambda p: (p.participant != human.participant, p.source != "console", p.session),
            )
            partner = ranked[0] if ranked else None
        if partner is not None:
            pairs.append((partner, human))
    return pairs


def human_pairs(
    results: Sequence[TrialResult], policy: str, task: str, human: str = HUMAN
) -> list[tuple[TrialResult, TrialResult]]:
    """(policy arm, human arm) on `task` for every trial of the arm labelled `human` (see
    `pair_arms`)."""
    humans = [r for r in results if r.policy == HUMAN and method_label(r) == human and r.setting == task]
    partners = [r for r in results if r.policy == policy and r.setting == task]
    return pair_arms(humans, partners)


def compare(results: Sequence[TrialResult], a: str, b: str, task: str) -> Comparison | None:
    """a − b in final rC over the units where both were measured; b may be a human arm."""
    if b == HUMAN:
        pairs = human_pairs(results, a, task)
    else:
        first, second = _bench(results, a, task), _bench(results, b, task)
        pairs = [(first[seed], second[seed]) for seed in sorted(first.keys() & second.keys())]
    if not pairs:
        return None
    difference = paired_difference(
        [first.relative_coverage for first, _ in pairs], [second.relative_coverage for _, second in pairs]
    )
    return Comparison(a, b, task, tuple(second.seed for _, second in pairs), difference)


def comparisons(
    results: Sequence[TrialResult], policies: Sequence[str], tasks: Sequence[str], baseline: str
) -> list[Comparison]:
    """Every policy against the baseline, and every policy against the human where one played."""
    found = []
    for task in tasks:
        for b in (baseline, HUMAN):
            for a in policies:
                if a != b and (comparison := compare(results, a, b, task)) is not None:
                    found.append(comparison)
    return found
