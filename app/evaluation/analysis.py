"""From trial results to the bench's findings: a summary per method and task, and paired comparisons.

The unit of pairing is the seed: every bench policy starts from the identical initial state for a
task and seed, so a − b is measured seed by seed. A human arm pairs with a policy through a
side-by-side pair recorded in the console when there is one (both arms on the same state there),
else with the bench's trial on the human session's task and seed.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..policies import HUMAN
from .results import TrialResult
from .stats import (
    Estimate,
    PairedDifference,
    Proportion,
    TimeToCriterion,
    holm,
    mean_ci,
    paired_difference,
    success_rate,
    time_to_criterion,
)

MWORD = "mword"
# What each ablation takes away from mWORD: its comparison with mWORD says whether that part helps.
ABLATIONS = {
    "mword-radial": "the Gabor direction (pushes radially from mWORD's point)",
    "mword-literal": "the project's changes to Algorithm 2 (the thesis's per-block sums as written)",
}

# A verdict needs the bootstrap interval to exclude 0 *and* the signed-rank test to agree: with few
# seeds the bootstrap interval is too narrow (4/4 wins cannot reach p < 0.05 in a signed-rank test).
SIGNIFICANCE = 0.05


def method_label(result: TrialResult) -> str:
    """How a result's method is named in the tables: console arms other than the human are marked."""
    if result.source == "console" and result.policy != HUMAN:
        return f"{result.policy} (console)"
    return result.policy


@dataclass(frozen=True)
class CellSummary:
    method: str
    task: str
    n: int
    steps: float  # mean steps taken (the thesis's column; read with the censored median beside it)
    final_coverage: float  # mean
    relative_coverage: Estimate
    success: Proportion
    normalized_improvement: Estimate
    to_criterion: TimeToCriterion
    refused: int


def trial_order(result: TrialResult) -> tuple[int, str]:
    """Seed order: the bootstrap resamples by position, so the order trials finished in (which differs
    between worker processes and Ray) must not reach it."""
    return result.seed, result.session


def summarize(results: Sequence[TrialResult], method: str, task: str, budget: int) -> CellSummary | None:
    rows = sorted((r for r in results if method_label(r) == method and r.task == task), key=trial_order)
    if not rows:
        return None
    return CellSummary(
        method=method,
        task=task,
        n=len(rows),
        steps=float(np.mean([r.steps for r in rows])),
        final_coverage=float(np.mean([r.final_coverage for r in rows])),
        relative_coverage=mean_ci([r.relative_coverage for r in rows]),
        success=success_rate(sum(r.reached_step is not None for r in rows), len(rows)),
        normalized_improvement=mean_ci(
            [r.normalized_improvement for r in rows if r.normalized_improvement is not None]
        ),
        to_criterion=time_to_criterion(
            [r.reached_step for r in rows], [r.followed_until(budget) for r in rows], budget
        ),
        refused=sum(r.refused for r in rows),
    )


@dataclass(frozen=True)
class Comparison:
    a: str
    b: str
    task: str
    seeds: tuple[int, ...]
    difference: PairedDifference  # of final relative coverage, a − b
    failed: tuple[str, ...] = ()  # seeds that could not be paired because an arm's trial failed
    p_adjusted: float = math.nan  # Holm-adjusted across the report's comparisons

    @property
    def p(self) -> float:
        """The p-value a verdict is judged by: Holm-adjusted once the family is known."""
        return self.difference.p_value if math.isnan(self.p_adjusted) else self.p_adjusted

    def verdict(self) -> str:
        d = self.difference
        where = f"{self.a} vs {self.b} on {self.task}"
        if d.n < 2:
            return f"{where}: {d.n} paired seed(s), too few to say."
        ci, mean = d.difference.ci, d.difference.mean
        clear = self.p < SIGNIFICANCE  # and the interval excludes 0: both, or it is not clear
        if clear and ci.low > 0:
            verb = f"{self.a} beats {self.b}"
        elif clear and ci.high < 0:
            verb = f"{self.a} does worse than {self.b}"
        else:
            verb = f"{self.a} does not clearly beat {self.b}"
        failed = f"; {len(self.failed)} seed(s) unpaired because a trial failed" if self.failed else ""
        return (
            f"{verb} on {self.task}: {mean:+.3f} rC, 95 % CI [{ci.low:.3f}, {ci.high:.3f}], "
            f"better on {d.wins}/{d.n} seeds (ties {d.ties}), Wilcoxon {format_p(d.p_value)}, "
            f"Holm {format_p(self.p)}{failed}."
        )


def format_p(p: float) -> str:
    return "p < 0.0001" if p < 1e-4 else f"p = {p:.4f}"


def _bench(results: Sequence[TrialResult], policy: str, task: str) -> dict[int, TrialResult]:
    return {r.seed: r for r in results if r.source == "bench" and r.policy == policy and r.task == task}


def human_pairs(
    results: Sequence[TrialResult], policy: str, task: str
) -> dict[int, tuple[TrialResult, TrialResult]]:
    """(policy arm, human arm) per seed: a console side-by-side pair first, else the bench's trial
    against the latest human session on that task and seed."""
    humans = sorted((r for r in results if r.policy == HUMAN and r.task == task), key=lambda r: r.session)
    by_pair = {(r.pair_id, r.policy): r for r in results if r.pair_id is not None and r.task == task}
    bench = _bench(results, policy, task)
    pairs: dict[int, tuple[TrialResult, TrialResult]] = {}
    for human in humans:  # later sessions overwrite earlier ones of the same seed
        partner = by_pair.get((human.pair_id, policy)) if human.pair_id is not None else None
        if partner is not None:
            pairs[human.seed] = (partner, human)
        elif human.seed in bench and not (human.seed in pairs and pairs[human.seed][0].source == "console"):
            pairs[human.seed] = (bench[human.seed], human)
    return pairs


def compare(
    results: Sequence[TrialResult], a: str, b: str, task: str, failed: Sequence[tuple[str, str, int]] = ()
) -> Comparison | None:
    """a − b in final rC over the seeds where both were measured; b may be the human. `failed`
    lists (policy, task, seed) trials that crashed: their seeds are named, not silently dropped."""
    if b == HUMAN:
        pairs = human_pairs(results, a, task)
    else:
        first, second = _bench(results, a, task), _bench(results, b, task)
        pairs = {seed: (first[seed], second[seed]) for seed in first.keys() & second.keys()}
    if not pairs:
        return None
    seeds = tuple(sorted(pairs))
    difference = paired_difference(
        [pairs[s][0].relative_coverage for s in seeds], [pairs[s][1].relative_coverage for s in seeds]
    )
    unpaired = tuple(
        f"seed {seed}: {policy} failed"
        for policy, where, seed in sorted(failed, key=lambda f: (f[2], f[0]))
        if where == task and policy in (a, b) and seed not in pairs
    )
    return Comparison(a, b, task, seeds, difference, unpaired)


def comparisons(
    results: Sequence[TrialResult],
    policies: Sequence[str],
    tasks: Sequence[str],
    baseline: str,
    failed: Sequence[tuple[str, str, int]] = (),
) -> list[Comparison]:
    """Every policy against the baseline, every policy against the human where one played, and
    mWORD against its ablations, with Holm-adjusted p-values over the whole family."""
    wanted = [(a, b) for b in (baseline, HUMAN) for a in policies if a != b]
    wanted += [(MWORD, b) for b in ABLATIONS if MWORD in policies and b in policies and b != baseline]
    found = []
    for task in tasks:
        for a, b in wanted:
            if (comparison := compare(results, a, b, task, failed)) is not None:
                found.append(comparison)
    adjusted = holm([c.difference.p_value for c in found])
    return [dataclasses.replace(c, p_adjusted=p) for c, p in zip(found, adjusted, strict=True)]
