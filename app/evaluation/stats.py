"""The bench's statistics, on plain numbers (no sessions, no files), all from scipy.stats.

Why these: with σ ≈ 0.13 rC per trial and 20 seeds a mean alone orders nothing, so every mean
carries a 95 % bootstrap interval; a success rate is a binomial proportion (Wilson interval,
sane at 0/n and n/n); steps to criterion are right-censored where the criterion was never met
(Kaplan–Meier via `scipy.stats.ecdf`), so a trial stopped early by a refused push is not counted
as a slow success; and policies that start from the identical state per seed are compared by
their paired differences (bootstrap CI, wins/ties/losses, Wilcoxon signed-rank).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

CONFIDENCE = 0.95
# Differences this small are ties: the sim is deterministic, so identical trials differ by 0 exactly,
# and float noise from the coverage ratio must not count as a win.
TIE = 1e-9
BOOTSTRAP_RESAMPLES = 9999
BOOTSTRAP_SEED = 0  # fixed, so the same trials give the same report (local, Ray, rerun)


@dataclass(frozen=True)
class Interval:
    low: float
    high: float

    def covers(self, value: float) -> bool:
        return self.low <= value <= self.high


@dataclass(frozen=True)
class Estimate:
    """A mean with its 95 % bootstrap interval (NaN bounds when fewer than two values)."""

    mean: float
    ci: Interval
    n: int


def _bootstrap_mean(data: np.ndarray, method: str) -> tuple[float, float]:
    result = stats.bootstrap(
        (data,),
        np.mean,
        confidence_level=CONFIDENCE,
        n_resamples=BOOTSTRAP_RESAMPLES,
        method=method,
        rng=np.random.default_rng(BOOTSTRAP_SEED),
    )
    low, high = result.confidence_interval
    return float(low), float(high)


def mean_ci(values: Sequence[float] | np.ndarray) -> Estimate:
    data = np.asarray(values, dtype=float)
    if data.size == 0:
        return Estimate(math.nan, Interval(math.nan, math.nan), 0)
    mean = float(data.mean())
    if data.size < 2:
        return Estimate(mean, Interval(math.nan, math.nan), 1)
    if np.ptp(data) == 0:  # every resample has the same mean; BCa would divide by zero
        return Estimate(mean, Interval(mean, mean), int(data.size))
    low, high = _bootstrap_mean(data, "BCa")
    if not (math.isfinite(low) and math.isfinite(high)):  # BCa degenerate (e.g. one outlier): percentile
        low, high = _bootstrap_mean(data, "percentile")
    return Estimate(mean, Interval(float(low), float(high)), int(data.size))


@dataclass(frozen=True)
class Proportion:
    successes: int
    n: int
    ci: Interval

    @property
    def rate(self) -> float:
        return self.successes / self.n if self.n else math.nan


def success_rate(successes: int, n: int) -> Proportion:
    """Binomial proportion with the Wilson score interval."""
    if n == 0:
        return Proportion(0, 0, Interval(math.nan, math.nan))
    ci = stats.binomtest(successes, n).proportion_ci(confidence_level=CONFIDENCE, method="wilson")
    return Proportion(successes, n, Interval(float(ci.low), float(ci.high)))


@dataclass(frozen=True)
class TimeToCriterion:
    """Steps until the criterion, right-censored where it was never met.

    `reached_by[k]` is the Kaplan–Meier estimate of the fraction of trials that meet the criterion
    by step k (k = 0 … budget); `median` is None when that curve never reaches one half.
    """

    reached: int
    censored: int
    reached_by: tuple[float, ...]
    median: int | None


def time_to_criterion(
    reached_at: Sequence[int | None], ended_at: Sequence[int], budget: int
) -> TimeToCriterion:
    """`reached_at[i]`: the step trial i met the criterion, or None; `ended_at[i]`: its last step."""
    events = [int(r) for r in reached_at if r is not None]
    censored = [int(end) for r, end in zip(reached_at, ended_at, strict=True) if r is None]
    steps = np.arange(budget + 1)
    if not events:
        curve = np.zeros(budget + 1)
    else:
        sample = stats.CensoredData(uncensored=events, right=censored) if censored else np.asarray(events)
        curve = np.asarray(stats.ecdf(sample).cdf.evaluate(steps), dtype=float)
    median = next((int(k) for k, value in zip(steps, curve, strict=True) if value >= 0.5), None)
    return TimeToCriterion(len(events), len(censored), tuple(float(v) for v in curve), median)


@dataclass(frozen=True)
class PairedDifference:
    """a − b over units (seeds) where both were measured from the same initial state."""

    difference: Estimate
    wins: int
    ties: int
    losses: int
    p_value: float  # Wilcoxon signed-rank, two-sided; 1.0 when every difference is a tie

    @property
    def n(self) -> int:
        return self.wins + self.ties + self.losses


def holm(p_values: Sequence[float]) -> tuple[float, ...]:
    """Holm–Bonferroni adjusted p-values (step-down, monotone, capped at 1): a family of
    comparisons in one report keeps its chance of any false verdict at the stated level."""
    order = sorted(range(len(p_values)), key=lambda i: p_values[i])
    adjusted = [1.0] * len(p_values)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(p_values) - rank) * p_values[i]))
        adjusted[i] = running
    return tuple(adjusted)


def paired_difference(a: Sequence[float], b: Sequence[float]) -> PairedDifference:
    if len(a) != len(b):
        raise ValueError(f"paired samples differ in length: {len(a)} and {len(b)}")
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    d[np.abs(d) <= TIE] = 0.0
    wins, losses = int((d > 0).sum()), int((d < 0).sum())
    ties = int(d.size) - wins - losses
    if wins + losses == 0:
        p_value = 1.0
    else:
        p_value = float(stats.wilcoxon(d, zero_method="wilcox", alternative="two-sided").pvalue)
    return PairedDifference(mean_ci(d), wins, ties, losses, p_value)
