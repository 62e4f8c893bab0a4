"""One trial's numbers, read back from its session folder (docs/ARCHITECTURE.md, "The session
record"), bench, report and console alike.

A finished session carries an `outcome` in session.json (stop code, steps, coverages). A session
without one was cut off: its stop is derived from the recorded stop rule when the rule had fired,
and otherwise it is torn (a crash or Ctrl-C mid-trial), which the bench reruns.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..engine import StopRule, normalized_improvement
from ..records import SessionHeader, Stop, StopCode
from ..session import Session, SessionError, load_session
from ..thesis import TARGET_RELATIVE_COVERAGE

DEFAULT_TARGET = TARGET_RELATIVE_COVERAGE  # for a session that recorded no stop rule
FINISHED = frozenset({StopCode.FLAT, StopCode.STEP_LIMIT, StopCode.OPERATOR, StopCode.REFUSED})


@dataclass(frozen=True)
class TrialResult:
    policy: str
    task: str
    seed: int | None  # None on hardware, where `cloth` and `replicate` name the starting state
    steps: int
    reference_coverage: float
    initial_coverage: float
    final_coverage: float
    relative_coverage: float
    normalized_improvement: float | None
    reached_step: int | None  # first step with rC > target, None: never within the budget
    stop: Stop
    source: str  # "bench" (run by this bench) or "console" (recorded by an operator)
    pair_id: str | None
    pair_arm: int | None
    session: str
    coverages: tuple[float, ...]
    # the trial's labels (app.records.TrialLabels): who acted, under which condition, on what
    participant: str | None = None
    condition: str | None = None
    cloth: str | None = None
    replicate: int | None = None
    # the wrinkle height of the last frame scored (None: the camera gave no depth)
    final_height_rms_mm: float | None = None
    heights_mm: tuple[float | None, ...] = ()  # the wrinkle height per scored step, as `coverages`

    @property
    def refused(self) -> bool:
        return self.stop.refused

    def followed_until(self, budget: int) -> int:
        """The last step this trial counts as observed for the criterion. A trial its policy ended
        (nothing executable left, or the budget spent) never reaches the criterion within the budget:
        a failure through step `budget`, not a trial that might have got there. Only a trial cut
        short from outside (e-stop, fault, operator, shutdown) is censored where it stopped."""
        if self.stop.code in (StopCode.REFUSED, StopCode.STEP_LIMIT, StopCode.FLAT):
            return max(budget, self.steps)
        return self.steps

    @property
    def finished(self) -> bool:
        """The trial ended the way a trial of the actor ends: the stop rule, the person's Done, or
        the policy having nothing to execute. An e-stop, a fault, a console closed or another trial
        started mid-way leave a trial that says nothing about the actor."""
        return self.stop.code in FINISHED

    @property
    def setting(self) -> str:
        """What a table groups the trial under: the task, and on hardware the cloth it ran on."""
        if self.seed is not None or self.cloth is None:
            return self.task
        return f"{self.task} · cloth {self.cloth}"


def recorded_stop_rule(header: SessionHeader) -> tuple[float, int | None]:
    """The session's (rC target, step budget) as recorded in its config; the budget may be absent."""
    stop = header.config.stop
    return (DEFAULT_TARGET, None) if stop is None else (stop.target_relative_coverage, stop.max_steps)


def derived_stop(session: Session) -> Stop | None:
    """The stop of a session without an outcome, or None when its stop rule had not fired."""
    target, max_steps = recorded_stop_rule(session.header)
    coverages = session.coverages
    if not coverages:
        return None
    rule = StopRule(target, max_steps if max_steps is not None else len(coverages))
    stop = rule.stop(len(coverages) - 1, coverages[-1] / session.header.reference_coverage)
    if stop is not None and stop.code is StopCode.STEP_LIMIT and max_steps is None:
        return None  # no budget recorded: running out of steps is not known
    return stop


def is_complete(session: Session) -> bool:
    return session.outcome is not None or derived_stop(session) is not None


def read_result(
    folder: Path,
    source: str,
    budget: int | None = None,
    target: float | None = None,
    require_complete: bool = True,
) -> TrialResult:
    """The result of the session in `folder` (see `session_result`)."""
    return session_result(load_session(folder), source, budget, target, require_complete)


def session_result(
    session: Session,
    source: str,
    budget: int | None = None,
    target: float | None = None,
    require_complete: bool = True,
) -> TrialResult:
    """A session's result, scored over at most `budget` steps against the rC `target` (None: the
    session's own recorded target).

    Raises SessionError for an empty session, one without a task, and (with `require_complete`) a
    torn one.
    """
    folder = session.folder
    if not session.steps:
        raise SessionError(f"{folder}: no steps recorded")
    header = session.header
    if header.task is None:
        raise SessionError(f"{folder}: no task recorded, so it belongs in no table row")
    if target is None:
        target = recorded_stop_rule(header)[0]
    stop = session.outcome.stop if session.outcome is not None else derived_stop(session)
    if stop is None:
        if require_complete:
            raise SessionError(f"{folder}: the trial did not finish (no outcome, stop rule not met)")
        stop = Stop(StopCode.CLOSED, "ended without an outcome (closed before the stop rule)")
    reference = header.reference_coverage
    coverages = tuple(session.coverages[: None if budget is None else budget + 1])
    relative = [c / reference for c in coverages]
    reached = next((k for k, value in enumerate(relative) if value > target), None)
    if len(coverages) < len(session.coverages):
        code = StopCode.FLAT if reached is not None else StopCode.STEP_LIMIT
        stop = Stop(code, f"scored at the bench's budget of {budget} steps (the session went on: {stop})")
    return TrialResult(
        policy=header.policy,
        task=header.task,
        seed=header.seed,
        steps=len(coverages) - 1,
        reference_coverage=reference,
        initial_coverage=coverages[0],
        final_coverage=coverages[-1],
        relative_coverage=relative[-1],
        normalized_improvement=normalized_improvement(coverages[-1], coverages[0], reference),
        reached_step=reached,
        stop=stop,
        source=source,
        pair_id=header.pair_id,
        pair_arm=header.pair_arm,
        session=str(folder),
        coverages=coverages,
        final_height_rms_mm=session.steps[len(coverages) - 1].height_rms_mm,
        heights_mm=tuple(step.height_rms_mm for step in session.steps[: len(coverages)]),
        participant=header.participant,
        condition=header.condition,
        cloth=header.cloth,
        replicate=header.replicate,
    )
