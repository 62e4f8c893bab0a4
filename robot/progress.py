"""Progress of a long build (a simulated task's initial state): steps done of a known total and
the time left at the pace so far, so the console and the terminal never wait in silence
(docs/ARCHITECTURE.md, "The console")."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class BuildProgress:
    what: str  # e.g. "easy seed 3"
    done: int
    total: int
    elapsed_s: float

    @property
    def eta_s(self) -> float | None:
        """Seconds left at the mean pace of the steps done (None before the first)."""
        if self.done <= 0:
            return None
        return self.elapsed_s / self.done * (self.total - self.done)

    def short(self) -> str:
        eta = self.eta_s
        left = "estimating time left" if eta is None else f"about {eta:.0f} s left"
        return f"step {self.done} of {self.total}, {self.elapsed_s:.0f} s so far, {left}"

    def line(self) -> str:
        return f"building {self.what}: {self.short()}"


Progress = Callable[[BuildProgress], None]


class StepCounter:
    """Counts a build's steps and reports each one; `finish` reports the total reached (a recipe
    that ends early skips its remaining steps)."""

    def __init__(self, what: str, total: int, report: Progress | None) -> None:
        self.what, self.total, self.done = what, total, 0
        self._report = report
        self._began = time.monotonic()
        self._say()

    def _say(self) -> None:
        if self._report is not None:
            elapsed = time.monotonic() - self._began
            self._report(BuildProgress(self.what, self.done, self.total, elapsed))

    def advance(self, steps: int = 1) -> None:
        if steps <= 0:
            return
        self.done = min(self.total, self.done + steps)
        self._say()

    def finish(self) -> None:
        if self.done < self.total:
            self.done = self.total
            self._say()
