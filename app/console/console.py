"""The operator console: per-page panels and live images around one `TrialEngine`.

The console only drives the engine; everything it records goes through the engine. Inputs that
change a trial are the controller's alone (observers see them disabled, and their edits are
reverted); view preferences (overlay layers, the view) belong to each page. A message goes to
the page that caused it; what every operator must know (e-stop, fault, a trial stopping, control
changing hands) goes to all. The page parts see the console only as `PageCommands` and a
`ConsoleSnapshot` (app/console/commands.py; docs/ARCHITECTURE.md, "The console").
"""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import viser

from perception.mword import DEFAULT_STRETCH_M
from robot.live import LiveCamera
from robot.protocols import DeviceUnavailable

from ..actions import ActionError
from ..engine import EngineBusy, Ticket, TrialEngine
from ..policies import HUMAN, available_policies
from ..profiles import PROFILES
from ..reach import ReachMap, reach_map
from . import status
from .clicks import HumanClicks
from .commands import ConsoleSnapshot, Handler
from .control import BadMessage, Colour, ControlLock, guarded
from .gate import start_server
from .pages import Pages
from .panel import TRIAL_FIXED
from .settings import TrialSettings
from .study_walk import StudyWalk
from .trial_ops import ConsoleState, TrialOps, blind
from .tuning import Tuning
from .view import ImageLayout
from .worker import Worker

log = logging.getLogger("mword.console")


class Console:
    def __init__(
        self,
        engine: TrialEngine,
        live: LiveCamera,
        host: str,
        port: int,
        task: str,
        seed: int,
        fps: float = 30.0,
        actor: str = "mword",
        token: str | None = None,
        study: StudyWalk | None = None,
        profiles: Path = PROFILES,
    ) -> None:
        self.rig, self.engine, self.live = engine.rig, engine, live
        self.lock = threading.RLock()
        config = engine.config
        self.actors = (HUMAN, *available_policies())
        self.state = ConsoleState(
            TrialSettings(
                actor,
                task,
                seed,
                round((config.mword.stretch.fixed_m or DEFAULT_STRETCH_M) * 100, 2),
                config.stop.max_steps,
                config.stop.target_relative_coverage,
            )
        )
        self.control = ControlLock()
        self.worker = Worker(engine.gate, self.notify, self.refresh)
        self.ops = TrialOps(engine, self.state, self.lock, self.report_all, self.refresh, self.control.holds)
        self.control.on_stop.append(self._stop_work)
        intrinsics = self.live.intrinsics
        self.layout = ImageLayout(intrinsics.width, intrinsics.height)
        self.messages: dict[int, str] = {}
        self._toasts: dict[int, list[tuple[Any, bool]]] = {}  # per page: (toast, is an alarm)
        self._toast_lock = threading.Lock()
        self.participant_client: int | None = None  # the page that typed the participant's label
        self.study = study
        self._robot_seen = (False, "")  # (e-stopped, fault line) last broadcast
        self._stop_told: object = None  # the trial whose stop was last broadcast
        self._reach: tuple[object, ReachMap | None] = (None, None)  # (camera pose, its reach)
        self._reach_wanted: object = None  # the camera pose being worked out
        self.clicks = HumanClicks(
            self.state, self.lock, engine, self.control, self.layout, self.notify, self.refresh
        )
        self.fps = fps
        self._ticked = 0.0
        # before the server: a page may connect as soon as it listens
        people = tuple(study.plan.participants) if study is not None else ()
        self.pages = Pages(
            self, self.snapshot, self.state.settings, self.actors, self.ops.sim, self.layout, people
        )
        self.tuning = Tuning(
            engine,
            live,
            self.control,
            profiles,
            lambda: self.state.settings.stretch_cm,
            lambda cm: self.state.settings.set("stretch_cm", cm, self.actors),
            self.notify,
            self.refresh,
        )
        self.server = start_server(host, port, token)
        self.pages.frames.loop = self.server.get_event_loop()  # frames are queued on viser's loop
        self.server.gui.configure_theme(
            control_width="large", dark_mode=False, show_logo=False, show_share_button=False
        )
        self.server.gui.main_panel.dock_right()
        self.server.on_client_connect(self.pages.connect)
        self.server.on_client_connect(self.tuning.connect)
        self.server.on_client_disconnect(self._on_disconnect)
        self.server.on_client_disconnect(self.tuning.drop)
        self.ops.update_proposal()
        self._running = True
        self._frame_thread = threading.Thread(target=self._frame_loop, name="console-frames", daemon=True)
        self._frame_thread.start()

    # --- messages ---------------------------------------------------------------------------
    def notify(
        self,
        client: viser.ClientHandle | None,
        title: str,
        body: str,
        color: Colour = "blue",
        sticky: bool = False,
    ) -> None:
        """To the page that caused it (its status line too); a sticky one stays until it is closed,
        or until that page's next action (a red alarm: until the e-stop is released)."""
        if client is None:
            return
        toast = client.add_notification(
            title, body, auto_close_seconds=None if sticky else 6.0, with_close_button=True, color=color
        )
        with self._toast_lock:
            self._toasts.setdefault(client.client_id, []).append((toast, sticky and color == "red"))
        self.messages[client.client_id] = f"{title}: {body}"

    def forget(self, client_id: int, alarms: bool = False) -> None:
        """Clear a page's toasts and status message: its next action makes them old news. An alarm
        (e-stop, fault) stays until `alarms` (the e-stop released)."""
        with self._toast_lock:
            toasts = self._toasts.pop(client_id, [])
            kept: list[tuple[Any, bool]] = [(toast, alarm) for toast, alarm in toasts if alarm and not alarms]
            if kept:
                self._toasts[client_id] = kept
        for toast, alarm in toasts:
            if (alarms or not alarm) and not toast._impl.removed:
                toast.remove()
        self.messages.pop(client_id, None)

    def broadcast(self, title: str, body: str, color: Colour = "blue") -> None:
        """To every page: events every operator must know; an alarm (red: e-stop, fault) stays on
        screen until closed, so an operator who looked away still sees it."""
        for client in self.server.get_clients().values():
            self.notify(client, title, body, color, sticky=color == "red")

    def report_all(self, message: str) -> None:
        """A line on every page's status (what the robot did); a trial's stop is told once, to all."""
        for client_id in list(self.messages) + list(self.server.get_clients()):
            self.messages[client_id] = message
        trial = self.engine.trial
        if trial is not None and trial.stop is not None and self._stop_told is not trial:
            self._stop_told = trial
            self.broadcast("Trial stopped", status.stop_line(trial.stop), "blue")

    def _study_progress(self) -> None:
        """Mark the study trial done once it has finished (checked every tick, and only while
        nothing holds the engine's gate: by then the session's outcome is on disk)."""
        if self.study is None or self.engine.busy:
            return
        finished = self.study.update(self.engine.snapshot().trial)
        if finished is not None:
            self.broadcast(
                "Study", f"{self.study.line(finished)}: done and marked in the plan's folder", "green"
            )

    def _pair_progress(self) -> None:
        """A pair arm whose trial has stopped goes into the pair's table and plot at once."""
        with self.lock:
            pair = self.state.pair
            taken = pair is not None and not self.engine.busy and pair.collect_stopped()
        if taken and pair is not None:
            after = (
                f"press Start pair / next arm for arm {len(pair.arms) + 1}"
                if not pair.done
                else "both arms are in the table"
            )
            self.broadcast("Pair", f"arm {len(pair.arms)} ({pair.arms[-1].actor}) is done: {after}", "green")

    def guard(self, handler: Handler, needs_control: bool = True, revert: Handler | None = None) -> Handler:
        """`handler` behind the control check; the page's old toasts and message go first."""
        checked = guarded(handler, self.control, self.notify, self.refresh, needs_control, revert)

        def callback(event: Any) -> None:
            if event.client_id is not None:
                self.forget(event.client_id)
            checked(event)

        return callback

    def who(self, client_id: int | None) -> str:
        """How messages name a page: its participant where the controller gave one."""
        participant = self.state.settings.participant
        if participant and client_id is not None and client_id == self.participant_client:
            return f"participant {participant}"
        return f"client {client_id}"

    def snapshot(self) -> ConsoleSnapshot:
        """The state every page renders, taken at once under the console's lock."""
        with self.lock:
            state, pair = self.state, self.state.pair
            finished = pair is not None and bool(pair.arms)
            engine = self.engine.snapshot()
            controller = self.control.holder
            return ConsoleSnapshot(
                engine=engine,
                settings=state.settings.values(),
                actor=state.settings.actor,
                pending=state.pending,
                second=state.second,
                planned=state.planned,
                proposal=state.proposal,
                auto_run=state.auto_run,
                moving_since=state.moving_since,
                rows=tuple(state.rows),
                pair_table=pair.table_markdown() if pair is not None and finished else None,
                pair_arms=tuple(tuple(arm.relative) for arm in pair.arms) if pair is not None else (),
                pair_actors=tuple(arm.actor for arm in pair.arms) if pair is not None else (),
                pair_heights=tuple(tuple(arm.heights) for arm in pair.arms) if pair is not None else (),
                controller=self.control.holder,
                robot_state=self.rig.robot.state(),
                estopped=self.ops.estopped,
                messages=dict(self.messages),
                controller_name=None
                if controller is None or controller != self.participant_client
                else self.who(controller),
                blind=blind(engine.trial, state.settings),
                study=None if self.study is None else self.study.status(),
                plan_check=state.plan_check,
                pair_next=None
                if pair is None or pair.next_actor is None or pair.running is not None
                else f"arm {len(pair.arms) + 1}, {pair.next_actor}",
                pair_done=pair is not None and pair.done,
                reach=self._reach_map(engine.last),
            )

    def _reach_map(self, observation: Any) -> ReachMap | None:
        """Where the finger may press, outlined on the image, from the robot's own guard: worked
        out once per camera pose on a thread of its own (thousands of offline IK solves: 0.3 s
        quiet, many seconds on a loaded machine), so no page waits for it; None until it is ready."""
        if observation is None:
            return None
        frame = observation.frame
        key = (repr(frame.intrinsics), np.asarray(frame.base_T_cam).tobytes())
        if self._reach[0] != key and self._reach_wanted != key and not self.ops.estopped:
            self._reach_wanted = key  # engaged, the guard refuses every push: asked again after

            def work() -> None:
                try:
                    found = reach_map(frame, self.rig.table, self.rig.robot.check_push)
                except Exception:  # the live view goes on without the outline
                    log.exception("could not work out the arm's reach on the image")
                    return
                if not self.ops.estopped:  # pressed meanwhile: every probe was refused
                    self._reach = (key, found)
                else:
                    self._reach_wanted = None

            threading.Thread(target=work, name="console-reach", daemon=True).start()
        return self._reach[1]

    # --- control ----------------------------------------------------------------------------
    def _stop_work(self, why: str) -> None:
        with self.lock:
            was_running = self.state.auto_run
            self.state.auto_run, self.state.interrupted = False, why
            self.state.clear_clicks()
        dropped = self.worker.drop()
        if was_running or dropped:
            log.info("auto-run ended / queued action dropped: %s", why)
        self.refresh()

    def watch_robot(self) -> None:
        """An e-stop or fault that did not come from this console (the robot's own button, a
        reflex) still ends Auto-run and reaches every page."""
        state = self.rig.robot.state()
        seen = (self.ops.estopped, state if state.startswith("fault") else "")
        if seen == self._robot_seen:
            return
        before, self._robot_seen = self._robot_seen, seen
        if seen[0] and not before[0]:
            self.control.interrupt("e-stop")
            self.broadcast("E-STOP", "the robot's e-stop is engaged", "red")
        if seen[1] and seen[1] != before[1]:
            self.control.interrupt("robot fault")
            self.broadcast("Robot fault", seen[1], "red")

    def _on_disconnect(self, client: viser.ClientHandle) -> None:
        self.pages.drop(client.client_id)
        with self._toast_lock:
            self._toasts.pop(client.client_id, None)
        self.messages.pop(client.client_id, None)
        if self.control.holds(client.client_id):
            self.control.lose(client.client_id, "the page disconnected or stopped answering")
            who = self.who(client.client_id)
            self.broadcast("Control", f"{who} disconnected: nobody has control", "yellow")
        self.refresh()

    def estop(self, event: Any) -> None:
        self.rig.robot.stop()
        self.control.interrupt("e-stop")
        self._robot_seen = (True, self._robot_seen[1])
        self.broadcast(
            "E-STOP", f"{self.who(event.client_id)} pressed the e-stop: the robot is stopped", "red"
        )

    def release_estop(self, event: Any) -> None:
        self.rig.robot.reset_stop()
        for client_id in list(self.server.get_clients()):
            self.forget(client_id, alarms=True)  # the red e-stop toasts end with the e-stop
        self.broadcast("E-stop released", f"{self.who(event.client_id)} released the e-stop", "green")

    def take_control(self, event: Any) -> None:
        self.control.take(event.client_id)
        self.broadcast("Control", f"{self.who(event.client_id)} has control", "green")

    def request_control(self, event: Any) -> None:
        holder = self.control.holder
        if holder is None:
            raise ActionError("nobody has control: press Take control")
        if holder == event.client_id:
            raise ActionError("you have control already")
        page = self.server.get_clients().get(holder)
        who = self.who(event.client_id)
        self.notify(
            page,
            "Control requested",
            f"{who} asks for control: press Release control to hand it over",
            "yellow",
            sticky=True,
        )
        self.notify(event.client, "Control requested", f"asked {self.who(holder)} to release control", "blue")

    def release_control(self, event: Any) -> None:
        self.control.lose(event.client_id, "released")
        with self.lock:
            self.state.clear_clicks()
        self.broadcast("Control", f"{self.who(event.client_id)} released control", "blue")

    # --- requests that move the robot: claimed here, in the callback ------------------------
    def _not_estopped(self) -> None:
        if self.ops.estopped:
            raise ActionError("the e-stop is engaged: release it first")

    def start_trial(self, event: Any) -> None:
        self._not_estopped()
        shown = self.pages.layers_on(event.client_id)
        self.worker.submit(
            "building the task" if self.ops.sim else "starting the trial",
            lambda ticket: self.ops.start(ticket, shown),
            event.client,
        )

    def execute(self, event: Any) -> None:
        self._not_estopped()
        plan = self.ops.plan_for_execute()
        think_s = self.ops.think_time()
        self.worker.submit("pushing", lambda ticket: self.ops.push(plan, ticket, think_s), event.client)

    def done(self, event: Any) -> None:
        who = self.who(event.client_id)
        self.worker.submit("ending the trial", lambda ticket: self.ops.done(who), event.client)

    def study_next(self, event: Any, participant: str) -> None:
        self._not_estopped()
        study = self.study
        if study is None:
            raise ActionError("no study plan: start the console with --study study.json")
        if study.current is not None:
            raise ActionError(f"{study.line(study.current[0])} is still running: finish it first")
        study.next_for(participant)  # an unknown participant is refused here, in the callback
        with self.lock:
            self.participant_client = event.client_id
        shown, owner = self.pages.layers_on(event.client_id), event.client_id
        self.worker.submit(
            "starting the study trial",
            lambda ticket: self.ops.study_next(ticket, shown, participant, study, owner),
            event.client,
        )

    def layer_switched(self, event: Any) -> None:
        if event.target.value and self.snapshot().blind:
            raise ActionError("this is a blind arm: mWORD's layers stay off until it ends")

    def bad_input(self, client: Any, error: BadMessage) -> None:
        log.warning("bad message from client %s: %s", client.client_id, error)
        self.notify(client, "Bad input", str(error), "red")  # the status line follows at the next refresh

    def click(self, event: Any) -> None:
        self.forget(event.client_id)
        self.clicks.on_click(event)

    def cancel_clicks(self, event: Any) -> None:
        self.clicks.cancel(event)

    def edit_setting(self, name: str, event: Any) -> None:
        if self.engine.busy:
            raise BadMessage(f"{name} cannot change while {self.engine.gate.what}")
        trial = self.engine.trial
        if name in TRIAL_FIXED and trial is not None and trial.stop is None:
            raise ActionError(f"{name} is fixed for the running trial: it applies at the next Start")
        with self.lock:
            self.state.settings.set(name, event.target.value, self.actors)
            if name == "actor":
                self.state.clear_clicks()
            if name == "participant":
                self.participant_client = event.client_id
        if name == "actor":
            self.ops.update_proposal()

    def set_auto(self, event: Any) -> None:
        value = event.target.value
        if not isinstance(value, bool):
            raise BadMessage(f"auto-run must be true or false, not {value!r}")
        if not value:
            with self.lock:
                self.state.auto_run = False
            return
        self._not_estopped()
        if self.state.settings.actor == HUMAN:
            raise ActionError("choose a policy as the actor to auto-run it")
        with self.lock:
            self.state.auto_run = True
        try:
            self.worker.submit(
                "auto-run", lambda ticket: self.ops.auto_run(event.client_id, ticket), event.client
            )
        except EngineBusy:
            with self.lock:
                self.state.auto_run = False
            raise

    def pair_next(self, event: Any, order: str) -> None:
        self._not_estopped()
        shown = self.pages.layers_on(event.client_id)
        self.worker.submit(
            "starting the next arm", lambda ticket: self.ops.pair_next(order, ticket, shown), event.client
        )

    def capture(self, event: Any) -> None:
        def work(ticket: Ticket) -> None:
            self.report_all(f"flat reference coverage {self.engine.capture_reference(ticket):.4f}")

        self.worker.submit("capturing the flat reference", work, event.client)

    # --- display ------------------------------------------------------------------------------
    def refresh(self) -> None:
        self.pages.refresh()
        self.tuning.refresh()

    def _frame_loop(self) -> None:
        """Send each page a frame when the picture or what is drawn on it changed."""
        while self._running:
            began = time.monotonic()
            try:
                frame = self.live.latest()
            except DeviceUnavailable as error:
                self.report_all(str(error))
                time.sleep(0.5)
                continue
            if frame is not None:
                try:
                    self.pages.send_frame(frame.image)
                except Exception:  # one bad frame must not end the live view
                    log.exception("could not draw a frame")
            self._tick()
            time.sleep(max(0.0, 1.0 / self.fps - (time.monotonic() - began)))

    def _tick(self) -> None:
        """Watch the robot and refresh the pages now and then ("moving 1.4 s" counts up)."""
        now = time.monotonic()
        period = 0.2 if self.state.moving_since is not None else 0.5
        if now - self._ticked > period:
            self._ticked = now
            self.watch_robot()
            self._study_progress()
            self._pair_progress()
            self.refresh()

    def stop(self) -> None:
        self._running = False
        self._frame_thread.join(timeout=5)
        self.tuning.stop()
        self.worker.shutdown()
        self.server.stop()
