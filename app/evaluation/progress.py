"""The bench's progress bar: trials done of all, ETA, failures, and each policy's running mean rC."""

from __future__ import annotations

import sys
from collections import defaultdict
from collections.abc import Sequence

from tqdm import tqdm

from .results import TrialResult
from .runners import Outcome
from .trials import TrialSpec


class ProgressBar:
    def __init__(self) -> None:
        self._bar: tqdm | None = None
        self._rc: dict[str, list[float]] = defaultdict(list)
        self._failed = 0

    def start(self, total: int, done: Sequence[TrialResult]) -> None:
        for result in done:
            self._rc[result.policy].append(result.relative_coverage)
        self._bar = tqdm(
            total=total,
            initial=len(done),
            unit="trial",
            file=sys.stderr,
            dynamic_ncols=True,
            desc="bench",
            smoothing=0.1,
        )
        self._postfix()

    def update(self, spec: TrialSpec, outcome: Outcome) -> None:
        if isinstance(outcome, TrialResult):
            self._rc[outcome.policy].append(outcome.relative_coverage)
        else:
            self._failed += 1
            if self._bar is not None:
                self._bar.write(f"mword bench: {spec.policy} {spec.task} seed {spec.seed} failed: {outcome}")
        self._postfix()
        if self._bar is not None:
            self._bar.update(1)

    def _postfix(self) -> None:
        means = " ".join(f"{p} {sum(v) / len(v):.3f}" for p, v in sorted(self._rc.items()))
        failed = f" | {self._failed} failed" if self._failed else ""
        if self._bar is not None:
            self._bar.set_postfix_str(f"mean rC: {means}{failed}" if means else failed, refresh=False)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
