"""The trial engine: observe → analyze → decide → act → log → stop rule.

The console and the headless runner drive this same object, so a trial means the same thing in
both. It is thread-safe: one action at a time (a second one while the robot moves is refused, not
queued), a plan made on an older camera frame is refused rather than replayed, and every completed
step is on disk before `execute` returns. Starting a trial is all-or-nothing: the previous trial is
closed first, and a start that fails leaves no trial open (so nothing can be logged into a trial
whose world was reset under it).
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from perception import MwordConfig, MwordResult, NoClothError, analyze
from perception.errors import MwordError
from robot.protocols import Camera, Push, PushReport, RobotFault, TargetRefused
from robot.rig import Rig

from .actions import MIN_PUSH_FRACTION, ActionError, PixelAction, executable_push
from .policies import Observation, Policy
from .session import SessionWriter, StepRecord, new_session_id, now_iso
from .thesis import MAX_STEPS, TARGET_RELATIVE_COVERAGE


class EngineBusy(MwordError, RuntimeError):
    """An action arrived while another one is running."""


@dataclass(frozen=True)
class StopRule:
    """The thesis's stop criterion: relative coverage above 0.99, or the step budget spent."""

    target_relative_coverage: float = TARGET_RELATIVE_COVERAGE
    max_steps: int = MAX_STEPS

    def reason(self, steps: int, relative_coverage: float | None) -> str | None:
        if relative_coverage is not None and relative_coverage > self.target_relative_coverage:
            return f"flat: relative coverage {relative_coverage:.3f} > {self.target_relative_coverage}"
        if steps >= self.max_steps:
            return f"step limit: {steps} of {self.max_steps} steps taken"
        return None


@dataclass(frozen=True)
class TrialConfig:
    mword: MwordConfig = MwordConfig()
    stop: StopRule = StopRule()
    min_push_fraction: float = MIN_PUSH_FRACTION  # shortest a refused push may be shortened to

    @property
    def stretch_px(self) -> float:
        """The fixed stretch distance the human's clicks share with mWORD."""
        return self.mword.stretch.fixed_px


@dataclass
class TrialState:
    policy: str
    task: str | None
    seed: int | None
    folder: Path
    coverages: list[float] = field(default_factory=list)
    actors: list[str] = field(default_factory=list)
    stop_reason: str | None = None

    @property
    def steps(self) -> int:
        return len(self.coverages) - 1


def mword_summary(result: MwordResult | None) -> dict[str, Any] | None:
    if result is None:
        return None
    return {
        "center_block": list(result.center_block),
        "stretch_direction": list(result.stretch_direction),
        "operation_point": None if result.operation_point is None else list(result.operation_point),
        "stretch_end": None if result.stretch_end is None else list(result.stretch_end),
        "operation_rule": result.operation_rule,
        "max_magnitude": float(result.magnitude.max()),
        "com": list(result.com),
    }


def normalized_improvement(coverage: float, initial: float, reference: float) -> float | None:
    """SoftGym's (c − c0) / (c_flat − c0); None when the cloth started flat."""
    return (coverage - initial) / (reference - initial) if reference - initial > 1e-9 else None


class TrialEngine:
    def __init__(
        self, rig: Rig, config: TrialConfig = TrialConfig(), sessions_root: Path = Path("sessions")
    ) -> None:
        self.rig, self.config, self.sessions_root = rig, config, Path(sessions_root)
        self.reference_coverage: float | None = None
        self.trial: TrialState | None = None
        self.last: Observation | None = None
        self._writer: SessionWriter | None = None
        self._action_lock = threading.Lock()
        self._state_lock = threading.RLock()

    @property
    def camera(self) -> Camera:
        return self.rig.camera

    # --- observing ---------------------------------------------------------------------------
    def observe(self) -> Observation:
        frame = self.rig.camera.read()
        try:
            result = analyze(frame.image, self.config.mword)
            observation = Observation(frame, result, result.coverage)
        except NoClothError as error:
            observation = Observation(frame, None, 0.0, str(error))
        with self._state_lock:
            self.last = observation
        return observation

    def relative(self, coverage: float) -> float | None:
        return None if not self.reference_coverage else coverage / self.reference_coverage

    def capture_reference(self) -> float:
        """Measure the flat cloth (the thesis's IC). In sim the flat cloth is loaded first."""
        with self._claim():
            return self._capture_reference()

    def _capture_reference(self) -> float:
        if self.rig.tasks is not None:
            self.rig.tasks.load("flat", 0)
        observation = self.observe()
        if observation.result is None:
            raise ActionError(f"cannot capture the flat reference: {observation.problem}")
        self.reference_coverage = observation.coverage
        if self._writer is not None:
            self._writer.update_header(reference_coverage=self.reference_coverage)
        return self.reference_coverage

    def _claim(self) -> _Claim:
        return _Claim(self._action_lock)

    # --- trials ------------------------------------------------------------------------------
    def start_trial(
        self,
        policy: str,
        task: str | None = None,
        seed: int | None = None,
        out: Path | None = None,
        pair_id: str | None = None,
        pair_arm: int | None = None,
    ) -> TrialState:
        """Begin a session: (sim) measure the flat reference and load the task; record step 0."""
        with self._claim():
            if self.rig.robot.estopped():
                raise ActionError("the e-stop is engaged: release it before starting a trial")
            self._end_trial("ended: a new trial was started")
            if self.rig.tasks is not None:
                if task is None or seed is None:
                    raise ActionError("a simulated trial needs a task and a seed")
                self._capture_reference()
                self.rig.tasks.load(task, seed)
            if self.reference_coverage is None:
                raise ActionError(
                    "capture the flat reference first: flatten the cloth by hand, then 'Capture flat'"
                )
            folder = Path(out) if out is not None else self.sessions_root / new_session_id(policy)
            writer = SessionWriter(
                folder,
                {
                    "backend": self.rig.name,
                    "camera": {"intrinsics": self.rig.camera.intrinsics.to_dict()},
                    "policy": policy,
                    "task": task,
                    "seed": seed,
                    "config": {
                        "mword": self.config.mword.to_dict(),
                        "stop": dataclasses.asdict(self.config.stop),
                        "min_push_fraction": self.config.min_push_fraction,
                    },
                    "reference_coverage": self.reference_coverage,
                    "pair_id": pair_id,
                    "pair_arm": pair_arm,
                },
            )
            try:
                observation = self.observe()
                trial = TrialState(policy, task, seed, folder)
                self._writer = writer
                with self._state_lock:
                    self.trial = trial
                self._record(observation, started=now_iso(), action=None, world=None, report=None)
            except BaseException:
                with self._state_lock:
                    self.trial = None
                self._writer = None
                writer.discard()
                raise
            return trial

    def _record(
        self,
        observation: Observation,
        started: str,
        action: PixelAction | None,
        world: Push | None,
        report: PushReport | None,
        fault: str | None = None,
    ) -> StepRecord:
        assert self.trial is not None and self._writer is not None
        step = len(self.trial.coverages)
        coverage = observation.coverage
        initial = self.trial.coverages[0] if self.trial.coverages else coverage
        try:
            frame, frame_error = self._writer.write_frame(step, observation.frame.image), None
        except OSError as error:  # the push has happened: record the step without its picture
            frame, frame_error = None, f"frame not written: {error}"
        record = StepRecord(
            step=step,
            policy=action.source if action else "observation",
            started=started,
            ended=now_iso(),
            coverage=coverage,
            relative_coverage=self.relative(coverage),
            normalized_improvement=normalized_improvement(coverage, initial, self.reference_coverage or 0.0),
            action=None
            if action is None
            else {"pixels": action.to_dict(), "metres": world.to_dict() if world else None},
            robot=None
            if report is None
            else {
                "message": report.message,
                "duration_s": report.duration_s,
                "sim_time_s": report.sim_time_s,
                "start": list(report.start),
                "end": list(report.end),
            },
            fault=fault,
            problem=observation.problem,
            estopped=report is not None and report.stopped,
            mword=mword_summary(observation.result),
            frame=frame,
            frame_error=frame_error,
        )
        self._writer.append_step(record)
        with self._state_lock:
            self.trial.coverages.append(coverage)
            if action is not None and action.source not in self.trial.actors:
                self.trial.actors.append(action.source)
                self._writer.update_header(actors=list(self.trial.actors))
            if record.estopped:
                self.trial.stop_reason = "e-stop: the push was interrupted; start a new trial"
            else:
                self.trial.stop_reason = self.config.stop.reason(self.trial.steps, self.relative(coverage))
        if self.trial.stop_reason is not None:
            self._writer.finish(self.outcome())
        return record

    # --- acting --------------------------------------------------------------------------------
    def propose(self, policy: Policy) -> PixelAction:
        observation = self.last or self.observe()
        if observation.result is None:
            raise ActionError(f"no proposal: {observation.problem}")
        return policy.decide(observation)

    def execute(self, action: PixelAction) -> StepRecord:
        """Send one action to the robot and record the step. Raises ActionError, EngineBusy,
        robot.protocols.TargetRefused (nothing moved, nothing recorded) or RobotFault (the step
        is recorded with the fault before the error is raised)."""
        if not self._action_lock.acquire(blocking=False):
            raise EngineBusy("the robot is moving: wait for the current step to finish")
        try:
            if self.trial is None:
                raise ActionError("no trial is running: start one first")
            if self.trial.stop_reason:
                raise ActionError(f"the trial has stopped ({self.trial.stop_reason}); start a new one")
            observation = self.last or self.observe()
            if action.frame_index is not None and action.frame_index != observation.frame.index:
                raise ActionError(
                    f"this plan was made on camera frame {action.frame_index}, the cloth has "
                    f"changed since (frame {observation.frame.index}): plan again"
                )
            world = executable_push(
                action,
                observation.frame,
                self.rig.table,
                self.rig.robot.check_push,
                self.config.min_push_fraction,
            )
            started = now_iso()
            try:
                report = self.rig.robot.push(world)
            except RobotFault as fault:
                self._record(self.observe(), started, action, world, None, fault=str(fault))
                raise
            return self._record(self.observe(), started, action, world, report)
        finally:
            self._action_lock.release()

    def run_policy(
        self,
        policy: Policy,
        should_continue: Callable[[], bool] = lambda: True,
        on_step: Callable[[StepRecord], None] | None = None,
    ) -> str:
        """Let a policy act until the stop rule (or `should_continue` says no). Returns why it stopped.

        A proposal the safety checks refuse, or none at all, ends the trial: a deterministic policy
        would only propose the same refused push again.
        """
        while self.trial is not None and self.trial.stop_reason is None and should_continue():
            try:
                record = self.execute(self.propose(policy))
            except (TargetRefused, ActionError) as error:
                self.stop_trial(f"{policy.name} could not act: {error}")
                break
            if on_step is not None:
                on_step(record)
        if self.trial is None:
            return "no trial"
        return self.trial.stop_reason or "stopped by the operator"

    def stop_trial(self, reason: str) -> None:
        """End the running trial with `reason` (recorded in the session's outcome)."""
        with self._state_lock:
            if self.trial is None or self.trial.stop_reason is not None:
                return
            self.trial.stop_reason = reason
        if self._writer is not None:
            self._writer.finish(self.outcome())

    @property
    def busy(self) -> bool:
        return self._action_lock.locked()

    def summary(self) -> dict[str, Any]:
        assert self.trial is not None
        return {"session": str(self.trial.folder), **self.outcome()}

    def outcome(self) -> dict[str, Any]:
        """What session.json's `outcome` holds (DESIGN.md contract 4)."""
        assert self.trial is not None
        coverages, reference = self.trial.coverages, self.reference_coverage or 0.0
        return {
            "stop_reason": self.trial.stop_reason,
            "steps": self.trial.steps,
            "reference_coverage": self.reference_coverage,
            "initial_coverage": coverages[0],
            "final_coverage": coverages[-1],
            "relative_coverage": self.relative(coverages[-1]),
            "normalized_improvement": normalized_improvement(coverages[-1], coverages[0], reference),
            "actors": list(self.trial.actors),
            "ended": now_iso(),
        }

    def _end_trial(self, reason: str) -> None:
        if self.trial is not None:
            self.stop_trial(reason)
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        with self._state_lock:
            self.trial = None

    def close(self) -> None:
        """Close the session; a trial still running is recorded as ended by the operator."""
        self._end_trial("stopped by the operator before the stop rule")


class _Claim:
    """The action lock taken without waiting: a second action while one runs is refused, not queued."""

    def __init__(self, lock: threading.Lock) -> None:
        self.lock = lock

    def __enter__(self) -> None:
        if not self.lock.acquire(blocking=False):
            raise EngineBusy("the robot is moving: wait for the current step to finish")

    def __exit__(self, *exc: object) -> None:
        self.lock.release()
