"""Sessions on disk → trial results, for `mword report` and the bench's human join alike.

Every session found under the given folders counts once: repeats of a task and seed are all kept
(a study's replicates are data, not overwrites). A session that cannot be read, has nobody acting
or mixes actors is skipped with one line saying why; one that did not finish the way a trial of
its actor ends (no outcome and the stop rule not met, an e-stop, a fault, the console closed or
another trial started mid-way; `TrialResult.finished`) is listed as incomplete, never counted.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from ..records import SessionHeader
from ..session import HEADER, SessionError, load_session
from .report import Skipped
from .results import TrialResult, session_result


@dataclass(frozen=True)
class Collected:
    results: tuple[TrialResult, ...]  # finished, one actor each: what the tables count
    incomplete: tuple[TrialResult, ...]  # listed with their stop, not counted
    skipped: tuple[Skipped, ...]  # not readable as one actor's trial, with the reason

    def listed(self) -> tuple[Skipped, ...]:
        """The skipped and the incomplete as one line each, for a report's list."""
        return self.skipped + tuple(
            Skipped(r.session, f"incomplete ({r.stop}): listed, not counted") for r in self.incomplete
        )


def session_folders(roots: Iterable[Path]) -> list[Path]:
    """Every folder holding a session.json under `roots` (a root may be a session itself), once each."""
    found: dict[Path, None] = {}
    for root in roots:
        if (root / HEADER).is_file():
            found[root] = None
        for header in sorted(root.rglob(HEADER)):
            found[header.parent] = None
    return sorted(found)


def collect_sessions(
    roots: Sequence[Path],
    source: str = "console",
    budget: int | None = None,
    target: float | None = None,
    wanted: Callable[[SessionHeader], bool] = lambda header: True,
) -> Collected:
    """Read every session under `roots`; `wanted` drops sessions silently (the bench keeps its own
    tasks and seeds), `budget` and `target` score them as `session_result` does."""
    results: list[TrialResult] = []
    incomplete: list[TrialResult] = []
    skipped: list[Skipped] = []
    for folder in session_folders(roots):
        try:
            session = load_session(folder)
        except SessionError as error:
            skipped.append(Skipped(str(folder), str(error)))
            continue
        info = session.header
        if not wanted(info):
            continue
        outcome = session.outcome
        actors = set((outcome.actors if outcome else None) or info.actors or [info.policy])
        if len(actors) > 1:
            skipped.append(Skipped(str(folder), f"mixed actors ({', '.join(sorted(actors))}): not one arm"))
            continue
        if len(session.steps) < 2:
            skipped.append(Skipped(str(folder), "0 steps: nobody acted"))
            continue
        try:
            result = session_result(session, source, budget, target, require_complete=False)
        except SessionError as error:
            skipped.append(Skipped(str(folder), str(error)))
            continue
        (results if result.finished else incomplete).append(result)
    return Collected(tuple(results), tuple(incomplete), tuple(skipped))
