"""From trial results to the bench's findings: a summary per method and task, and paired comparisons.

The unit of pairing is the seed: every bench policy starts from the identical initial state for a
task and seed, so a − b is measured seed by seed. Every human trial pairs with a policy's (see
`pair_arms`): through a side-by-side pair recorded in the console when there is one (both arms on
the same state there), else with a trial from the same start — the same task and seed in sim, the
same task, cloth and replicate on hardware.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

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
        to_criterion=time_to_criterion(
            [r.reached_step for r in rows], [r.followed_until(budget) for r in rows], budget
        ),
        refused=sum(r.refused for r in rows),
    )


@dataclass(frozen=True)
class Metric:
    """What a comparison measures. `improvement(a, b)` is signed so that > 0 means a did better:
    a − b for coverage, b − a for the wrinkle height (lower is flatter)."""

    name: str
    unit: str
    value: Callable[[TrialResult], float | None]
    higher_is_better: bool

    def improvement_label(self, a: str, b: str) -> str:
        return f"{a} − {b}" if self.higher_is_better else f"{b} − {a}"


RC = Metric("rC", "rC", lambda r: r.relative_coverage, True)
HEIGHT = Metric("wrinkle height", "mm", lambda r: r.final_height_rms_mm, False)


@dataclass(frozen=True)
class Comparison:
    a: str
    b: str
    task: str
    seeds: tuple[int | None, ...]  # of the pairs, in order (a seed repeats when it was replicated)
    difference: PairedDifference  # a's improvement over b in `metric` (> 0: a did better)
    failed: tuple[str, ...] = ()  # seeds that could not be paired because an arm's trial failed
    p_adjusted: float = math.nan  # Holm-adjusted across the report's comparisons
    metric: Metric = RC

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
            f"{verb} on {self.task} in {self.metric.name}: {mean:+.3f} {self.metric.unit} "
            f"({self.metric.improvement_label(self.a, self.b)}), 95 % CI [{ci.low:.3f}, {ci.high:.3f}], "
            f"better on {d.wins}/{d.n} seeds (ties {d.ties}), Wilcoxon {format_p(d.p_value)}, "
            f"Holm {format_p(self.p)}{failed}."
        )


def format_p(p: float) -> str:
    return "p < 0.0001" if p < 1e-4 else f"p = {p:.4f}"


def seed_means(results: Sequence[TrialResult], policy: str, task: str, metric: Metric) -> dict[int, float]:
    """The policy's bench `metric` on `task` per seed, the mean over the seed's replicates
    (`mword bench --repeats`): a stochastic policy's runs on one seed are one unit of the paired
    design, not several. Runs without the measure do not count; a seed with none is left out."""
    values: dict[int, list[float]] = {}
    for r in results:
        if r.source == "bench" and r.policy == policy and r.task == task and r.seed is not None:
            if (value := metric.value(r)) is not None:
                values.setdefault(r.seed, []).append(float(value))
    return {seed: sum(v) / len(v) for seed, v in values.items()}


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


def compare(
    results: Sequence[TrialResult],
    a: str,
    b: str,
    task: str,
    failed: Sequence[tuple[str, str, int]] = (),
    metric: Metric = RC,
) -> Comparison | None:
    """a's improvement over b in `metric` over the units where both were measured; b may be a
    human arm. `failed` lists (policy, task, seed) trials that crashed: their seeds are named, not
    silently dropped."""
    seeds: tuple[int | None, ...]
    if b == HUMAN:
        pairs = human_pairs(results, a, task)
        pairs = [(x, y) for x, y in pairs if metric.value(x) is not None and metric.value(y) is not None]
        ours = [float(metric.value(x) or 0.0) for x, _ in pairs]
        theirs = [float(metric.value(y) or 0.0) for _, y in pairs]
        seeds = tuple(second.seed for _, second in pairs)
    else:
        first, second = seed_means(results, a, task, metric), seed_means(results, b, task, metric)
        common = sorted(first.keys() & second.keys())
        ours, theirs, seeds = [first[s] for s in common], [second[s] for s in common], tuple(common)
    if not seeds:
        return None
    difference = (
        paired_difference(ours, theirs) if metric.higher_is_better else paired_difference(theirs, ours)
    )
    unpaired = tuple(
        f"seed {seed}: {policy} failed"
        for policy, where, seed in sorted(failed, key=lambda f: (f[2], f[0]))
        if where == task and policy in (a, b) and seed not in seeds
    )
    return Comparison(a, b, task, seeds, difference, unpaired, metric=metric)


def comparisons(
    results: Sequence[TrialResult],
    policies: Sequence[str],
    tasks: Sequence[str],
    baseline: str,
    failed: Sequence[tuple[str, str, int]] = (),
) -> list[Comparison]:
    """Every policy against the baseline, every policy against the human where one played, and
    mWORD against its ablations — in final rC, and in final wrinkle height where it was measured —
    with Holm-adjusted p-values over the whole family."""
    wanted = [(a, b) for b in (baseline, HUMAN) for a in policies if a != b]
    wanted += [(MWORD, b) for b in ABLATIONS if MWORD in policies and b in policies and b != baseline]
    found = []
    for metric in (RC, HEIGHT):
        for task in tasks:
            for a, b in wanted:
                if (comparison := compare(results, a, b, task, failed, metric)) is not None:
                    found.append(comparison)
    adjusted = holm([c.difference.p_value for c in found])
    return [dataclasses.replace(c, p_adjusted=p) for c, p in zip(found, adjusted, strict=True)]
