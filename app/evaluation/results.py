"""One trial's numbers, read back from its session folder (contract 4), bench and console alike.

A finished session carries an `outcome` in session.json (stop reason, steps, coverages, and for a
side-by-side arm its `pair_id`/`pair_arm`). Older sessions have none: then the numbers come from
steps.jsonl and the stop reason from the recorded stop rule, and a session the rule says was still
running is torn (a crash or Ctrl-C mid-trial), which the bench reruns.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..engine import normalized_improvement
from ..session import Session, SessionError, load_session
from ..thesis import TARGET_RELATIVE_COVERAGE

DEFAULT_TARGET = TARGET_RELATIVE_COVERAGE  # for a session that recorded no stop rule
REFUSED = "could not act"  # how the engine's stop reason says a push was refused or impossible


@dataclass(frozen=True)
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
    reached_step: int | None  # first step with rC > target, None: never within the budget (censored)
    stop_reason: str
    source: str  # "bench" (run by this bench) or "console" (recorded by an operator)
    pair_id: str | None
    pair_arm: int | None
    session: str
    coverages: tuple[float, ...]

    @property
    def refused(self) -> bool:
        return REFUSED in self.stop_reason


def recorded_stop_rule(header: dict[str, Any]) -> tuple[float, int | None]:
    """The session's (rC target, step budget) as recorded in its config; the budget may be absent."""
    stop = (header.get("config") or {}).get("stop") or {}
    return float(stop.get("target_relative_coverage", DEFAULT_TARGET)), stop.get("max_steps")


def derived_stop_reason(session: Session) -> str | None:
    """The stop reason of a session without an outcome, or None when its stop rule had not fired."""
    target, max_steps = recorded_stop_rule(session.header)
    coverages, reference = session.coverages, float(session.header["reference_coverage"])
    if coverages and coverages[-1] / reference > target:
        return f"flat: relative coverage {coverages[-1] / reference:.3f} > {target}"
    if coverages and max_steps is not None and len(coverages) - 1 >= int(max_steps):
        return f"step limit: {len(coverages) - 1} of {max_steps} steps taken"
    return None


def is_complete(session: Session) -> bool:
    return session.outcome is not None or derived_stop_reason(session) is not None


def read_result(
    folder: Path,
    source: str,
    budget: int | None = None,
    target: float = DEFAULT_TARGET,
    require_complete: bool = True,
) -> TrialResult:
    """The result of the session in `folder` (see `session_result`)."""
    return session_result(load_session(folder), source, budget, target, require_complete)


def session_result(
    session: Session,
    source: str,
    budget: int | None = None,
    target: float = DEFAULT_TARGET,
    require_complete: bool = True,
) -> TrialResult:
    """A session's result, scored over at most `budget` steps against the rC `target`.

    Raises SessionError for an empty session, and (with `require_complete`) a torn one.
    """
    folder = session.folder
    if not session.steps:
        raise SessionError(f"{folder}: no steps recorded")
    header = session.header
    if header.get("task") is None or header.get("seed") is None:
        raise SessionError(f"{folder}: no task and seed recorded, so it pairs with no bench trial")
    outcome = session.outcome
    stop_reason = outcome.get("stop_reason") if outcome is not None else derived_stop_reason(session)
    if stop_reason is None:
        if require_complete:
            raise SessionError(f"{folder}: the trial did not finish (no outcome, stop rule not met)")
        stop_reason = "ended without an outcome (closed before the stop rule)"
    reference = float(header["reference_coverage"])
    coverages = tuple(session.coverages[: None if budget is None else budget + 1])
    if len(coverages) < len(session.coverages):
        stop_reason = f"scored at the bench's budget of {budget} steps ({stop_reason})"
    relative = [c / reference for c in coverages]
    reached = next((k for k, value in enumerate(relative) if value > target), None)
    pair_id = header.get("pair_id") or (outcome or {}).get("pair_id")
    pair_arm = header.get("pair_arm") or (outcome or {}).get("pair_arm")
    return TrialResult(
        policy=str(header["policy"]),
        task=str(header["task"]),
        seed=int(header["seed"]),
        steps=len(coverages) - 1,
        reference_coverage=reference,
        initial_coverage=coverages[0],
        final_coverage=coverages[-1],
        relative_coverage=relative[-1],
        normalized_improvement=normalized_improvement(coverages[-1], coverages[0], reference),
        reached_step=reached,
        stop_reason=str(stop_reason),
        source=source,
        pair_id=None if pair_id is None else str(pair_id),
        pair_arm=None if pair_arm is None else int(pair_arm),
        session=str(folder),
        coverages=coverages,
    )
