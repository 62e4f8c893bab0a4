"""What the console asks of the engine: start a trial, one push, Auto-run, the next pair arm.

Each runs on the worker holding the engine's busy-gate `Ticket`. Every plan (the human's clicks, a policy's
proposal) carries the camera frame it was planned on; the engine refuses it once the frame has
changed, so a plan is never replayed on a different cloth.
"""

from __future__ import annotations

import dataclasses
import html
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from ..actions import ActionError, PixelAction
from ..engine import StopRule, Ticket, TrialConfig, TrialEngine, TrialSnapshot
from ..pairing import TrialPair
from ..policies import HUMAN, Policy, make_policy
from ..reach import PlanCheck
from ..records import StopCode, TrialLabels
from ..session import StepRecord
from ..study import ASSISTED
from .settings import TrialSettings
from .study_walk import StudyWalk


def condition_of(actor: str, settings: TrialSettings) -> str:
    """The arm a trial runs under: `human` (blind), `human-assisted`, or the policy's name."""
    if actor != HUMAN:
        return actor
    return ASSISTED if settings.assisted else HUMAN


def blind(trial: TrialSnapshot | None, settings: TrialSettings) -> bool:
    """Whether mWORD's layers are off on every page: during (and after) a human trial not run as
    `human-assisted`, and before a trial while a blind human arm is chosen. A trial's own recorded
    condition decides, so changing the settings mid-trial cannot unblind it."""
    if trial is not None:
        return trial.policy == HUMAN and trial.labels.condition != ASSISTED
    return condition_of(settings.actor, settings) == HUMAN


@dataclass
class ConsoleState:
    settings: TrialSettings
    pending: tuple[float, float] | None = None
    second: tuple[float, float] | None = None
    planned: PixelAction | None = None
    plan_check: PlanCheck | None = None  # what the guard makes of `planned` (refused: why)
    proposal: PixelAction | None = None
    auto_run: bool = False
    moving_since: float | None = None
    shown_at: float | None = None  # when the current frame of the trial reached the console
    rows: list[str] = field(default_factory=list)  # the steps table, one markdown row per step
    pair: TrialPair | None = None
    interrupted: str | None = None  # why work was last stopped ("client 2 lost control: ...")

    def clear_clicks(self) -> None:
        self.pending, self.second, self.planned, self.plan_check = None, None, None, None


class TrialOps:
    def __init__(
        self,
        engine: TrialEngine,
        state: ConsoleState,
        lock: threading.RLock,
        report: Callable[[str], None],
        changed: Callable[[], None],
        holds: Callable[[int | None], bool],
    ) -> None:
        self.engine, self.state, self.lock = engine, state, lock
        self.report, self.changed, self.holds = report, changed, holds
        self._policy: tuple[tuple[str, Path | None], Policy] | None = None

    @property
    def sim(self) -> bool:
        return self.engine.rig.tasks is not None

    @property
    def estopped(self) -> bool:
        return self.engine.rig.robot.estopped()

    def policy(self) -> Policy:
        """The chosen policy for the running trial, built once per trial and actor (a random
        policy keeps its generator, seeded by the trial's seed)."""
        trial = self.engine.trial
        key = (self.state.settings.actor, trial.folder if trial is not None else None)
        if self._policy is None or self._policy[0] != key:
            seed = trial.seed if trial is not None and trial.seed is not None else 0
            self._policy = (key, make_policy(key[0], self.engine.policy_context(seed)))
        return self._policy[1]

    def trial_config(self) -> TrialConfig:
        """The panel's stretch (in metres on the cloth: the engine turns it into this camera's
        pixels) and stop rule, read at trial start so a trial keeps one."""
        s, mword = self.state.settings, self.engine.default_config.mword
        stretch = dataclasses.replace(mword.stretch, fixed_m=s.stretch_cm / 100)
        return dataclasses.replace(
            self.engine.default_config,
            mword=dataclasses.replace(mword, stretch=stretch),
            stop=StopRule(s.target_rc, s.max_steps),
        )

    def new_trial(self) -> None:
        with self.lock:
            self.state.clear_clicks()
            self.state.proposal, self.state.rows = None, []
        self.changed()

    def labels(self, actor: str, shown: list[str], replicate: int | None = None) -> TrialLabels:
        """What the session records of who ran the trial and what they saw: a blind arm showed
        no mWORD layer whatever the page's boxes said; on hardware the cloth and replicate."""
        s = self.state.settings
        condition = condition_of(actor, s)
        return TrialLabels(
            participant=s.participant or None,
            condition=condition,
            shown_layers=[] if condition == HUMAN else list(shown),
            cloth=None if self.sim else s.cloth,
            replicate=replicate if self.sim else s.replicate,
        )

    def start(self, ticket: Ticket, shown: list[str], replicate: int | None = None) -> None:
        s = self.state.settings
        if not self.sim and not s.cloth:
            raise ActionError(
                "give the cloth's label (and the replicate) before starting a trial on the robot"
            )
        self.new_trial()
        with self.lock:
            self.state.pair = None  # a trial of its own: the pair's table and curves leave the pages
        self.engine.start_trial(
            s.actor,
            s.task,
            s.seed if self.sim else None,
            config=self.trial_config(),
            labels=self.labels(s.actor, shown, replicate),
            ticket=ticket,
        )
        self.after_step(None)
        where = (
            f"{s.task} seed {s.seed}" if self.sim else f"{s.task}, cloth {s.cloth} replicate {s.replicate}"
        )
        self.report(f"trial started: {condition_of(s.actor, s)}, {s.task} {where}")

    def study_next(
        self, ticket: Ticket, shown: list[str], participant: str, walk: StudyWalk, owner: int
    ) -> None:
        """Start the participant's next trial of the plan exactly as planned (actor, task, seed,
        arm, replicate); a policy arm then runs on Auto-run."""
        planned = walk.next_for(participant)
        if planned is None:
            self.report(f"participant {participant} has done every trial of the plan")
            return
        with self.lock:
            s = self.state.settings
            s.actor, s.task, s.seed = planned.policy, planned.task, planned.seed
            s.assisted, s.participant = planned.arm == ASSISTED, participant
        self.start(ticket, shown, planned.replicate)
        trial = self.engine.trial
        assert trial is not None
        walk.started(planned, trial.folder)
        self.report(walk.line(planned))
        if planned.policy != HUMAN and trial.stop is None:
            with self.lock:
                self.state.auto_run = True
            self.auto_run(owner, ticket)

    def think_time(self) -> float | None:
        """Seconds since the current frame reached the console (taken when Execute arrives)."""
        shown = self.state.shown_at
        return None if shown is None else max(0.0, time.monotonic() - shown)

    def done(self, who: str) -> None:
        """The person ends the running trial: the human's judgement that the cloth is flat enough
        (the thesis's human stopped when coverage converged)."""
        trial = self.engine.trial
        if trial is None or trial.stop is not None:
            raise ActionError("no trial is running")
        self.engine.stop_trial(StopCode.OPERATOR, f"{who} pressed Done")
        self.update_proposal()
        self.report(f"trial ended by {who}")

    def plan_for_execute(self) -> PixelAction:
        """The action Execute would send, taken in the caller's thread when the request arrives."""
        with self.lock:
            plan = self.state.planned if self.state.settings.actor == HUMAN else self.state.proposal
        if plan is None:
            raise ActionError(
                "nothing to execute: click the operation point, then the direction"
                if self.state.settings.actor == HUMAN
                else "no proposal yet: start a trial"
            )
        return plan

    def push(self, plan: PixelAction, ticket: Ticket, think_s: float | None = None) -> None:
        with self.lock:
            self.state.moving_since = time.monotonic()
        self.changed()
        try:
            record = self.engine.execute(plan, ticket, think_s)
        finally:
            with self.lock:
                self.state.moving_since = None
        self.after_step(record)
        metres = record.action.metres if record.action is not None and record.action.shortened else None
        shortened = (
            f" (push shortened to {metres.distance * 100:.1f} of "
            f"{metres.requested_distance * 100:.1f} cm to stay in reach)"
            if metres is not None
            else ""
        )
        self.report(f"step {record.step}: rC {record.relative_coverage or 0:.3f}{shortened}")

    def auto_run(self, owner: int, ticket: Ticket) -> None:
        """The policy acts until the stop rule, or until Auto-run is off, control changes hands
        or the e-stop is pressed (checked before every push)."""
        policy = self.policy()

        def keep_going() -> bool:
            return self.state.auto_run and not self.estopped and self.holds(owner)

        def on_step(record: StepRecord) -> None:
            self.after_step(record)
            self.changed()

        with self.lock:
            self.state.moving_since, self.state.interrupted = time.monotonic(), None
        try:
            stop = self.engine.run_policy(policy, keep_going, on_step, ticket)
        finally:
            with self.lock:
                self.state.auto_run, self.state.moving_since = False, None
        self.update_proposal()
        if stop is not None:
            self.report(f"auto-run ended: {stop}")
            return
        why = self.state.interrupted or (
            "the e-stop" if self.estopped else "control changed hands" if not self.holds(owner) else None
        )
        self.report(f"auto-run ended before the stop rule: {why or 'Auto-run was switched off'}")

    def after_step(self, record: StepRecord | None) -> None:
        if record is not None:
            self.add_row(record)
        else:
            first = self.engine.trial
            if first is not None:
                with self.lock:
                    self.state.rows = [
                        f"| 0 | start | {self.engine.relative(first.coverages[0]) or 0:.3f} | |"
                    ]
        with self.lock:
            self.state.clear_clicks()
            self.state.shown_at = time.monotonic()
            if self.state.auto_run:
                self.state.moving_since = time.monotonic()
        self.update_proposal()

    def add_row(self, record: StepRecord) -> None:
        message = record.robot.message if record.robot is not None else None
        notes = [
            n
            for n in (
                "E-STOPPED" if record.estopped else None,
                f"fault: {record.fault}" if record.fault else None,
                "shortened" if record.action is not None and record.action.shortened else None,
                message if message != "pushed" else None,
                record.frame_error,
            )
            if n
        ]
        with self.lock:
            self.state.rows.append(
                f"| {record.step} | {record.policy} | "
                f"{record.relative_coverage or 0:.3f} | {html.escape('; '.join(notes))} |"
            )

    def update_proposal(self) -> None:
        with self.lock:
            self.state.proposal = None
            actor, last = self.state.settings.actor, self.engine.last
            if actor == HUMAN or last is None or last.result is None or self.engine.trial is None:
                return
            try:
                self.state.proposal = self.engine.propose(self.policy())
            except ActionError as error:
                self.report(str(error))

    def pair_next(self, order: str, ticket: Ticket, shown: list[str]) -> None:
        s = self.state.settings
        if self.state.pair is None or self.state.pair.done:
            first, second = (part.strip() for part in order.split("→"))
            self.state.pair = TrialPair(self.engine, s.task, s.seed if self.sim else None, (first, second))
        self.new_trial()
        pair = self.state.pair
        actor = pair.next_arm(self.trial_config(), ticket, lambda actor: self.labels(actor, shown))
        if actor is None:
            self.report("pair finished: both arms are in the table and the plot")
            return
        with self.lock:
            s.actor = actor
        self.after_step(None)
        self.report(f"pair arm {len(pair.arms) + 1}: {actor} on the same initial state")
