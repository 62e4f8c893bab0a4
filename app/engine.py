"""The trial engine: observe → analyze → decide → act → record → stop rule.

The console and the headless runner drive this same object, so a trial means the same thing in
both (docs/ARCHITECTURE.md, "The trial engine"). It is thread-safe and has the one busy gate of the
product: one action at a time (a second one while the robot moves is refused, not queued); a caller
that must claim the gate before its work starts on another thread (the console's worker) holds a
`Ticket` and passes it in. A plan made on an older camera frame is refused rather than replayed,
and every completed step is on disk before `execute` returns. Starting a trial is all-or-nothing:
the previous trial is closed first, and a start that fails leaves no trial open and no folder.
How a trial ended is a `StopCode` with a sentence for people (`app.records.Stop`).
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import msgspec

from perception import MwordConfig, MwordResult, NoClothError, analyze
from perception.errors import MwordError
from perception.height import measure_height
from robot.geometry import TableGeometry
from robot.progress import BuildProgress, Progress
from robot.protocols import Camera, Frame, Push, PushReport, RobotFault, TargetRefused
from robot.rig import Rig

from .actions import MIN_PUSH_FRACTION, ActionError, PixelAction, executable_push, stretch_pixels
from .policies import Observation, Policy, PolicyContext
from .records import (
    FORMAT_VERSION,
    CameraRecord,
    IntrinsicsRecord,
    MetrePush,
    MwordSummary,
    Outcome,
    PixelPush,
    PushRecord,
    RobotReport,
    SessionHeader,
    StepRecord,
    Stop,
    StopCode,
    StopRuleRecord,
    TrialConfigRecord,
    TrialLabels,
)
from .session import RecordError, SessionWriter, new_session_id, now_iso
from .thesis import MAX_STEPS, TARGET_RELATIVE_COVERAGE


class BuildAbandoned(ActionError):
    """A task build ended by `abandon_build` (the console is closing)."""


class EngineBusy(MwordError, RuntimeError):
    """An action arrived while another one is running."""


@dataclass(frozen=True)
class StopRule:
    """The thesis's stop criterion: relative coverage above the target, or the step budget spent."""

    target_relative_coverage: float = TARGET_RELATIVE_COVERAGE
    max_steps: int = MAX_STEPS

    def stop(self, steps: int, relative_coverage: float | None) -> Stop | None:
        if relative_coverage is not None and relative_coverage > self.target_relative_coverage:
            return Stop(
                StopCode.FLAT, f"relative coverage {relative_coverage:.3f} > {self.target_relative_coverage}"
            )
        if steps >= self.max_steps:
            return Stop(StopCode.STEP_LIMIT, f"{steps} of {self.max_steps} steps taken")
        return None

    def to_record(self) -> StopRuleRecord:
        return StopRuleRecord(self.target_relative_coverage, self.max_steps)


@dataclass(frozen=True)
class TrialConfig:
    mword: MwordConfig = MwordConfig()
    stop: StopRule = StopRule()
    min_push_fraction: float = MIN_PUSH_FRACTION  # shortest a refused push may be shortened to
    profile: str | None = None  # the perception profile `mword` was loaded from (app.profiles)

    @property
    def stretch_px(self) -> float:
        """The fixed stretch distance the human's clicks share with every policy."""
        return self.mword.stretch.fixed_px

    def for_frame(self, frame: Frame, table: TableGeometry) -> TrialConfig:
        """This config with a stretch in metres turned into this camera's pixels (the trial's
        frames are all taken from the observation pose, so one conversion holds for the trial)."""
        stretch = self.mword.stretch
        if stretch.fixed_m is None:
            return self
        pixels = round(stretch_pixels(stretch.fixed_m, frame, table), 2)
        mword = dataclasses.replace(self.mword, stretch=dataclasses.replace(stretch, fixed_px=pixels))
        return dataclasses.replace(self, mword=mword)

    def to_record(self) -> TrialConfigRecord:
        return TrialConfigRecord(
            self.mword.to_dict(), self.stop.to_record(), self.min_push_fraction, self.profile
        )


@dataclass
class TrialState:
    policy: str
    task: str | None
    seed: int | None
    folder: Path
    config: TrialConfig
    labels: TrialLabels = TrialLabels()
    coverages: list[float] = field(default_factory=list)
    actors: list[str] = field(default_factory=list)
    stop: Stop | None = None
    heights: list[float | None] = field(default_factory=list)  # wrinkle height (mm RMS) per step

    @property
    def steps(self) -> int:
        return len(self.coverages) - 1


@dataclass(frozen=True)
class TrialSnapshot:
    """A running or stopped trial as it was at one instant, for pages that render it."""

    policy: str
    task: str | None
    seed: int | None
    folder: Path
    config: TrialConfig
    coverages: tuple[float, ...]
    relative: tuple[float, ...]  # rC per step (0 where no reference was captured)
    actors: tuple[str, ...]
    stop: Stop | None
    labels: TrialLabels = TrialLabels()
    heights: tuple[float | None, ...] = ()  # wrinkle height (mm RMS) per step; None: no depth

    @property
    def steps(self) -> int:
        return len(self.coverages) - 1


@dataclass(frozen=True)
class EngineSnapshot:
    trial: TrialSnapshot | None
    config: TrialConfig  # the running trial's, else the engine's default
    reference_coverage: float | None
    busy: str | None  # what holds the gate, if anything
    last: Observation | None


def mword_summary(result: MwordResult | None) -> MwordSummary | None:
    if result is None:
        return None
    return MwordSummary(
        center_block=(int(result.center_block[0]), int(result.center_block[1])),
        stretch_direction=(float(result.stretch_direction[0]), float(result.stretch_direction[1])),
        operation_point=None if result.operation_point is None else _pixel(result.operation_point),
        stretch_end=None if result.stretch_end is None else _pixel(result.stretch_end),
        operation_rule=result.operation_rule,
        max_magnitude=float(result.magnitude.max()),
        com=_pixel(result.com),
    )


def _pixel(point: tuple[float, float]) -> tuple[float, float]:
    return (float(point[0]), float(point[1]))


def push_record(action: PixelAction, world: Push | None) -> PushRecord:
    metres = None
    if world is not None:
        metres = MetrePush(world.point, world.direction, world.distance, world.requested_distance)
    return PushRecord(
        PixelPush(action.start, action.end, action.source, action.frame_index), metres, action.tries
    )


def robot_report(report: PushReport) -> RobotReport:
    return RobotReport(report.message, report.duration_s, report.sim_time_s, report.start, report.end)


def normalized_improvement(coverage: float, initial: float, reference: float) -> float | None:
    """SoftGym's (c − c0) / (c_flat − c0); None when the cloth started flat."""
    return (coverage - initial) / (reference - initial) if reference - initial > 1e-9 else None


class Ticket:
    """Proof that its holder claimed the engine's busy gate."""

    def __init__(self, what: str) -> None:
        self.what = what
        self.detail = ""  # how far it has got (a task build's steps), said after `what`


class BusyGate:
    """The one "is the robot busy?" of the product. `claim` never waits: a second action while one
    runs is refused, not queued."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._ticket: Ticket | None = None

    def claim(self, what: str) -> Ticket:
        if not self._lock.acquire(blocking=False):
            holder = self._ticket.what if self._ticket is not None else "another action"
            raise EngineBusy(f"the robot is busy ({holder}): wait for it to finish")
        self._ticket = Ticket(what)
        return self._ticket

    def release(self, ticket: Ticket) -> None:
        if ticket is not self._ticket:
            raise RuntimeError("releasing a busy-gate ticket that is not the current one")
        self._ticket = None
        self._lock.release()

    @contextmanager
    def held(self, what: str, ticket: Ticket | None) -> Iterator[None]:
        """Run under `ticket` if the caller holds the gate, else claim it for the duration."""
        if ticket is not None:
            if ticket is not self._ticket:
                raise RuntimeError("this busy-gate ticket was already released")
            yield
            return
        own = self.claim(what)
        try:
            yield
        finally:
            self.release(own)

    def note(self, detail: str) -> None:
        """Say how far the running action has got (shown after what it is, e.g. on the status)."""
        ticket = self._ticket
        if ticket is not None:
            ticket.detail = detail

    @property
    def what(self) -> str | None:
        ticket = self._ticket
        if ticket is None:
            return None
        return f"{ticket.what} ({ticket.detail})" if ticket.detail else ticket.what


class TrialEngine:
    def __init__(
        self, rig: Rig, config: TrialConfig = TrialConfig(), sessions_root: Path = Path("sessions")
    ) -> None:
        self.rig, self.default_config, self.sessions_root = rig, config, Path(sessions_root)
        self.reference_coverage: float | None = None
        self.trial: TrialState | None = None
        self.last: Observation | None = None
        self.gate = BusyGate()
        self._writer: SessionWriter | None = None
        self._outcome_pending = False  # the trial stopped but the disk refused its outcome
        self._state_lock = threading.RLock()
        self.build_listeners: list[Progress] = []  # hear a task build's steps (the terminal)
        self._abandon = threading.Event()

    @property
    def camera(self) -> Camera:
        return self.rig.camera

    @property
    def config(self) -> TrialConfig:
        """The running trial's settings (fixed at its start), else the engine's default."""
        trial = self.trial
        return trial.config if trial is not None else self.default_config

    def policy_context(self, seed: int) -> PolicyContext:
        """What a policy for the running trial is built from: its mWORD settings (a stretch in
        metres already in this camera's pixels), its shortening rule, so the policy checks its
        proposals exactly as `execute` will, and its replicate label (a stochastic policy's run
        of the seed draws its own stream)."""
        trial, config = self.trial, self.config
        replicate = trial.labels.replicate if trial is not None else None
        return PolicyContext(config.mword, seed, self.rig, config.min_push_fraction, replicate)

    @property
    def busy(self) -> bool:
        return self.gate.what is not None

    def snapshot(self) -> EngineSnapshot:
        with self._state_lock:
            trial = self.trial
            view = None
            if trial is not None:
                view = TrialSnapshot(
                    trial.policy,
                    trial.task,
                    trial.seed,
                    trial.folder,
                    trial.config,
                    tuple(trial.coverages),
                    tuple(self.relative(c) or 0.0 for c in trial.coverages),
                    tuple(trial.actors),
                    trial.stop,
                    trial.labels,
                    tuple(trial.heights),
                )
            return EngineSnapshot(view, self.config, self.reference_coverage, self.gate.what, self.last)

    # --- observing ---------------------------------------------------------------------------
    def observe(self) -> Observation:
        frame = self.rig.camera.read()
        try:
            result = analyze(frame.image, self.config.mword)
            height = None
            if frame.depth_m is not None:
                height = measure_height(
                    frame.depth_m,
                    result.mask,
                    frame.intrinsics.K,
                    frame.base_T_cam,
                    self.rig.table.cloth_top_z,
                )
            observation = Observation(frame, result, result.coverage, height=height)
        except NoClothError as error:
            observation = Observation(frame, None, 0.0, str(error))
        with self._state_lock:
            self.last = observation
        return observation

    def relative(self, coverage: float) -> float | None:
        return None if not self.reference_coverage else coverage / self.reference_coverage

    def _load(self, task: str, seed: int) -> None:
        """Load a simulated task, its build's progress on the gate (so every page's status shows
        it) and to `build_listeners`."""
        assert self.rig.tasks is not None

        def building(progress: BuildProgress) -> None:
            if self._abandon.is_set():
                raise BuildAbandoned(f"the build of {progress.what} was abandoned")
            self.gate.note(progress.short())
            for listener in self.build_listeners:
                listener(progress)

        self.rig.tasks.load(task, seed, building)

    def load_task(self, task: str, seed: int, ticket: Ticket | None = None) -> Observation:
        """Put the simulated cloth in the task's initial state (building it if not cached) and
        observe it: what `mword serve` does in the background once its address is printed."""
        with self.gate.held("building the task", ticket):
            self._load(task, seed)
            return self.observe()

    def abandon_build(self) -> None:
        """End a running task build at its next step (BuildAbandoned), so closing never waits
        for a minute-long build; later builds are refused the same way."""
        self._abandon.set()

    def capture_reference(self, ticket: Ticket | None = None) -> float:
        """Measure the flat cloth (the thesis's IC). In sim the flat cloth is loaded first."""
        with self.gate.held("capturing the flat reference", ticket):
            return self._capture_reference()

    def _capture_reference(self) -> float:
        if self.rig.tasks is not None:
            self._load("flat", 0)
        observation = self.observe()
        if observation.result is None:
            raise ActionError(f"cannot capture the flat reference: {observation.problem}")
        self.reference_coverage = observation.coverage
        if self._writer is not None:
            self._writer.update_header(reference_coverage=self.reference_coverage)
        return self.reference_coverage

    # --- trials ------------------------------------------------------------------------------
    def start_trial(
        self,
        policy: str,
        task: str | None = None,
        seed: int | None = None,
        out: Path | None = None,
        pair_id: str | None = None,
        pair_arm: int | None = None,
        config: TrialConfig | None = None,
        labels: TrialLabels = TrialLabels(),
        ticket: Ticket | None = None,
    ) -> TrialState:
        """Begin a session: (sim) measure the flat reference and load the task; record step 0.
        `config` (default: the engine's) holds for the whole trial."""
        with self.gate.held("starting a trial", ticket):
            if self.rig.robot.estopped():
                raise ActionError("the e-stop is engaged: release it before starting a trial")
            self._end_trial(Stop(StopCode.NEW_TRIAL, "a new trial was started"))
            config = config or self.default_config
            if self.rig.tasks is not None:
                if task is None or seed is None:
                    raise ActionError("a simulated trial needs a task and a seed")
                self._capture_reference()
                self._load(task, seed)
            if self.reference_coverage is None:
                raise ActionError(
                    "capture the flat reference first: flatten the cloth by hand, then 'Capture flat'"
                )
            config = config.for_frame(self.rig.camera.read(), self.rig.table)
            folder = Path(out) if out is not None else self.sessions_root / new_session_id(policy)
            intrinsics = self.rig.camera.intrinsics
            header = SessionHeader(
                format_version=FORMAT_VERSION,
                id=folder.name,
                created=now_iso(),
                backend=self.rig.name,
                camera=CameraRecord(
                    IntrinsicsRecord(
                        intrinsics.width,
                        intrinsics.height,
                        intrinsics.fx,
                        intrinsics.fy,
                        intrinsics.cx,
                        intrinsics.cy,
                        [float(v) for v in intrinsics.distortion],
                    )
                ),
                policy=policy,
                task=task,
                seed=seed,
                config=config.to_record(),
                reference_coverage=self.reference_coverage,
                pair_id=pair_id,
                pair_arm=pair_arm,
                **msgspec.structs.asdict(labels),
            )
            writer = SessionWriter(folder, header)
            trial = TrialState(policy, task, seed, folder, config, labels)
            try:
                with self._state_lock:
                    self.trial, self._writer = trial, writer
                self._record(self.observe(), started=now_iso(), action=None, world=None, report=None)
            except BaseException:
                with self._state_lock:
                    self.trial, self._writer = None, None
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
        think_s: float | None = None,
    ) -> StepRecord:
        """Write one step (all-or-nothing, `SessionWriter`), then apply the stop rule. Raises
        RecordError when the step could not be written: nothing of it is on disk."""
        trial, writer = self.trial, self._writer
        assert trial is not None and writer is not None
        step = len(trial.coverages)
        coverage = observation.coverage
        initial = trial.coverages[0] if trial.coverages else coverage
        try:
            frame, frame_error = writer.write_frame(step, observation.frame.image), None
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
            action=None if action is None else push_record(action, world),
            robot=None if report is None else robot_report(report),
            fault=fault,
            problem=observation.problem,
            estopped=report is not None and report.stopped,
            mword=mword_summary(observation.result),
            frame=frame,
            frame_error=frame_error,
            height_rms_mm=None if observation.height is None else observation.height.height_rms_mm,
            max_ridge_mm=None if observation.height is None else observation.height.max_ridge_mm,
            think_s=think_s,
        )
        try:
            writer.append_step(record)
        except RecordError:
            if frame is not None:
                writer.remove_frame(frame)  # a picture of a step that is not on record is no record
            raise
        with self._state_lock:
            trial.coverages.append(coverage)
            trial.heights.append(record.height_rms_mm)
            new_actor = action is not None and action.source not in trial.actors
            if action is not None and new_actor:
                trial.actors.append(action.source)
            if record.estopped:
                trial.stop = Stop(StopCode.ESTOP, "the e-stop interrupted the push; start a new trial")
            elif fault is not None:
                trial.stop = Stop(StopCode.FAULT, f"the robot faulted: {fault}")
            else:
                trial.stop = trial.config.stop.stop(trial.steps, self.relative(coverage))
        if new_actor:
            try:
                writer.update_header(actors=list(trial.actors))
            except RecordError as error:
                detail = f"step {step} is recorded, but its actor could not be added to the header ({error})"
                self._outcome_pending = True  # whatever stops the trial, close writes its outcome
                self.stop_trial(StopCode.FAULT, f"{detail} — the trial is stopped")
                raise RecordError(f"{detail} — the trial is stopped") from None
        if trial.stop is not None:
            self._write_outcome()
        return record

    # --- acting --------------------------------------------------------------------------------
    def propose(self, policy: Policy) -> PixelAction:
        observation = self.last or self.observe()
        if observation.result is None:
            raise ActionError(f"no proposal: {observation.problem}")
        return policy.decide(observation)

    def execute(
        self, action: PixelAction, ticket: Ticket | None = None, think_s: float | None = None
    ) -> StepRecord:
        """Send one action to the robot and record the step (`think_s`: the seconds the person who
        pressed Execute had the step's frame in front of them). Raises ActionError, EngineBusy,
        robot.protocols.TargetRefused (nothing moved, nothing recorded), RobotFault (the step is
        recorded with the fault and the trial stopped before the error is raised) or RecordError
        (the push happened but could not be recorded: the trial is stopped)."""
        with self.gate.held("pushing", ticket):
            trial = self.trial
            if trial is None:
                raise ActionError("no trial is running: start one first")
            if trial.stop is not None:
                raise ActionError(f"the trial has stopped ({trial.stop}); start a new one")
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
                trial.config.min_push_fraction,
            )
            started = now_iso()
            try:
                report = self.rig.robot.push(world)
            except RobotFault as fault:
                self._record_after_push(self.observe(), started, action, world, None, str(fault), think_s)
                raise
            return self._record_after_push(self.observe(), started, action, world, report, None, think_s)

    def _record_after_push(
        self,
        observation: Observation,
        started: str,
        action: PixelAction,
        world: Push,
        report: PushReport | None,
        fault: str | None = None,
        think_s: float | None = None,
    ) -> StepRecord:
        """The robot has moved: a step that cannot be written stops the trial (no more motion while
        nothing can be recorded) and says exactly what happened."""
        try:
            return self._record(observation, started, action, world, report, fault, think_s)
        except RecordError as error:
            if self.trial is not None and self.trial.stop is not None:
                raise  # the step is on record; what failed after it has stopped the trial already
            detail = f"the push happened; it could not be recorded ({error}) — the trial is stopped"
            self.stop_trial(StopCode.FAULT, detail)
            raise RecordError(detail) from None

    def run_policy(
        self,
        policy: Policy,
        should_continue: Callable[[], bool] = lambda: True,
        on_step: Callable[[StepRecord], None] | None = None,
        ticket: Ticket | None = None,
    ) -> Stop | None:
        """Let a policy act until the stop rule (or `should_continue` says no). Returns how the
        trial stopped, or None when `should_continue` ended the run with the trial still open.

        A proposal the safety checks refuse, or none at all, ends the trial as `refused`: a policy
        with alternatives has tried them before proposing (app/policies/fallback.py), so nothing
        executable is left; a robot fault ends it as `fault`.
        """
        while self.trial is not None and self.trial.stop is None and should_continue():
            try:
                record = self.execute(self.propose(policy), ticket)
            except (TargetRefused, ActionError) as error:
                self.stop_trial(StopCode.REFUSED, f"{policy.name} could not act: {error}")
                break
            except RobotFault:
                break  # recorded, and the trial stopped as `fault`, by execute
            if on_step is not None:
                on_step(record)
        return None if self.trial is None else self.trial.stop

    def stop_trial(self, code: StopCode, detail: str) -> None:
        """End the running trial (recorded in the session's outcome)."""
        with self._state_lock:
            trial = self.trial
            if trial is None or trial.stop is not None:
                return
            trial.stop = Stop(code, detail)
        self._write_outcome()

    def _write_outcome(self) -> None:
        """The outcome into session.json; if the disk refuses it now, `close` tries again (until
        then the session reads as cut off, which is what a reader should assume)."""
        if self._writer is None:
            return
        try:
            self._writer.finish(self.outcome())
            self._outcome_pending = False
        except RecordError:
            self._outcome_pending = True

    def summary(self) -> dict[str, object]:
        """`mword trial`'s last stdout line (docs/ARCHITECTURE.md, "Commands")."""
        outcome = self.outcome()
        return {
            "session": str(self.trial.folder if self.trial else ""),
            "stop": str(outcome.stop.code),
            "stop_detail": outcome.stop.detail,
            "steps": outcome.steps,
            "reference_coverage": outcome.reference_coverage,
            "initial_coverage": outcome.initial_coverage,
            "final_coverage": outcome.final_coverage,
            "relative_coverage": outcome.relative_coverage,
            "normalized_improvement": outcome.normalized_improvement,
            "actors": outcome.actors,
        }

    def outcome(self) -> Outcome:
        """What session.json's `outcome` holds once the trial has stopped (or is being closed)."""
        trial = self.trial
        assert trial is not None and self.reference_coverage is not None
        coverages, reference = trial.coverages, self.reference_coverage
        return Outcome(
            stop=trial.stop or Stop(StopCode.CLOSED, "the trial was still running"),
            steps=trial.steps,
            reference_coverage=reference,
            initial_coverage=coverages[0],
            final_coverage=coverages[-1],
            relative_coverage=coverages[-1] / reference,
            normalized_improvement=normalized_improvement(coverages[-1], coverages[0], reference),
            actors=list(trial.actors),
            ended=now_iso(),
        )

    def _end_trial(self, stop: Stop) -> None:
        if self.trial is not None:
            self.stop_trial(stop.code, stop.detail)
            if self._outcome_pending:
                self._write_outcome()
        if self._writer is not None:
            self._writer.close()
        with self._state_lock:
            self.trial, self._writer = None, None

    def close(self) -> None:
        """Close the session; a trial still running is recorded as `closed`."""
        self._end_trial(Stop(StopCode.CLOSED, "the console or runner closed before the stop rule"))
