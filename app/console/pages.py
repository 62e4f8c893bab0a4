"""Every connected page: its panel, its own copy of the live image, its view; building them on
connect, wiring their widgets to the console's `PageCommands`, and showing each a
`ConsoleSnapshot` (docs/ARCHITECTURE.md, "The console")."""

from __future__ import annotations

import html
import logging
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import viser

from ..policies import HUMAN, available_policies
from . import plots, status
from .commands import ConsoleSnapshot, Handler, PageCommands
from .control import check_before_cast
from .frames import FrameSender, encode_jpeg
from .panel import SETTINGS, ClientPanel, PanelView
from .picture import Marks, Picture
from .settings import NUMBERS, TrialSettings, check_sent
from .view import ImageLayout, fit, keep_flat

log = logging.getLogger("mword.console")

PAIR_INTRO = (
    "_Two arms on the same task and seed, each from the same initial "
    "state. An arm ends at the stop rule or when you press the button._"
)
STEPS_HEADER = "| step | actor | rC | note |\n|---|---|---|---|"
PAIR_ORDERS = tuple(f"{HUMAN} → {p}" for p in available_policies()) + tuple(
    f"{p} → {HUMAN}" for p in available_policies()
)


@dataclass
class Page:
    client: viser.ClientHandle
    panel: ClientPanel
    image: viser.ImageHandle
    pair_order: Any
    pair_table: Any
    pair_button: Any
    last_image: np.ndarray | None = None  # the frame last sent, and what was drawn on it
    last_marks: tuple = ()
    saved_layers: dict[str, bool] | None = None  # the page's own layer choice, kept over a blind arm


def stage_of(snap: ConsoleSnapshot) -> str:
    """Which step of the workflow the controller is at (a key of status.HINTS)."""
    trial = snap.engine.trial
    if trial is None:
        return "start"
    if trial.stop is not None:
        return "pair_next" if snap.pair_next else "pair_done" if snap.pair_done else "stopped"
    if snap.actor != HUMAN:
        return "policy"
    if snap.planned and snap.plan_check is not None and not snap.plan_check.allowed:
        return "refused"
    return "ready" if snap.planned else "second" if snap.pending else "first"


class Pages:
    def __init__(
        self,
        commands: PageCommands,
        snapshot: Callable[[], ConsoleSnapshot],
        settings: TrialSettings,
        actors: tuple[str, ...],
        sim: bool,
        layout: ImageLayout,
        participants: tuple[str, ...] = (),
    ) -> None:
        self.commands, self.snapshot = commands, snapshot
        self.participants = participants  # the study plan's, when the console walks one
        self.settings, self.actors, self.sim, self.layout = settings, actors, sim, layout
        self.pages: dict[int, Page] = {}
        self.picture = Picture()
        self.frames = FrameSender()  # its loop is attached once the server runs (Console)
        self._lock = threading.Lock()
        self._refreshing = threading.RLock()

    def connect(self, client: viser.ClientHandle) -> None:
        do = self.commands
        panel = ClientPanel(client, self.settings, self.actors, self.sim, bool(self.participants))
        blank = np.zeros((self.layout.height, self.layout.width, 3), np.uint8)
        image = self.layout.add_image(client.scene, 0, blank)
        with panel.pair_folder:
            order = client.gui.add_dropdown("Order", PAIR_ORDERS, initial_value=f"{HUMAN} → mword")
            button = client.gui.add_button("Start pair / next arm", color="blue")
            table = client.gui.add_markdown(PAIR_INTRO)
        page = Page(client, panel, image, order, table, button)
        if self.participants:
            with panel.study_folder:
                who = client.gui.add_dropdown("Study participant", self.participants)
                start = client.gui.add_button("Start next study trial", color="blue")
            start.on_click(do.guard(lambda e: do.study_next(e, str(who.value))))
            panel.study_start = start
        guard = do.guard
        panel.estop.on_click(guard(do.estop, needs_control=False))
        panel.release_estop.on_click(guard(do.release_estop))
        panel.take.on_click(guard(do.take_control, needs_control=False))
        panel.request.on_click(guard(do.request_control, needs_control=False))
        panel.estop_key.on_trigger(guard(do.estop, needs_control=False))
        panel.release.on_click(guard(do.release_control))
        panel.start.on_click(guard(self._confirmed(client, do.start_trial, "start a new trial")))
        panel.execute.on_click(guard(do.execute))
        panel.done.on_click(guard(do.done))
        panel.enter.on_trigger(guard(do.execute))
        panel.cancel.on_click(guard(do.cancel_clicks))
        panel.escape.on_trigger(guard(do.cancel_clicks))
        panel.capture.on_click(guard(do.capture))
        panel.auto.on_update(guard(do.set_auto, revert=lambda e: panel.revert_auto(self.snapshot().auto_run)))
        button.on_click(
            guard(
                self._confirmed(
                    client, lambda e: do.pair_next(e, str(order.value)), "start the next pair arm"
                )
            )
        )
        for name in SETTINGS:
            panel.inputs[name].on_update(guard(*self._setting_handlers(panel, name)))
        check_before_cast(
            client,
            {name: panel.inputs[name] for name in NUMBERS},
            check_sent,
            lambda name, error: do.bad_input(client, error),
        )
        for box in panel.layers.values():  # read per frame: the page's own view, off in a blind arm
            box.on_update(guard(do.layer_switched, needs_control=False, revert=self._layer_off))
        panel.reset_view.on_click(lambda event: fit(client, self.layout))
        image.on_click(do.click)
        keep_flat(client, self.layout)
        with self._lock:
            self.pages[client.client_id] = page
        self.refresh()

    def _setting_handlers(self, panel: ClientPanel, name: str) -> tuple[Handler, bool, Handler]:
        """(edit, needs control, revert) for one setting's input."""

        def edit(event: Any) -> None:
            self.commands.edit_setting(name, event)

        def revert(event: Any) -> None:
            panel.revert(name, self.snapshot().settings[name])

        return edit, True, revert

    def _confirmed(self, client: viser.ClientHandle, handler: Handler, what: str) -> Handler:
        """`handler` at once when no trial is running; else only after the person confirms, in a
        dialog on their page, that the running trial ends (a misclick must not end a trial)."""

        def ask(event: Any) -> None:
            trial = self.snapshot().engine.trial
            if trial is None or trial.stop is not None:
                handler(event)
                return
            with client.gui.add_modal("End the running trial?") as modal:
                client.gui.add_markdown(
                    f"The trial running now ({trial.policy}, step {trial.steps}) ends (recorded as "
                    f"ended by a new trial) if you {what}."
                )
                yes = client.gui.add_button(f"End it and {what}", color="red")
                no = client.gui.add_button("Keep the running trial", color="gray")

            def go(confirmed: Any) -> None:
                modal.close()
                handler(confirmed)

            yes.on_click(self.commands.guard(go))
            no.on_click(lambda _: modal.close())

        return ask

    @staticmethod
    def _layer_off(event: Any) -> None:
        event.target.value = False

    def layers_on(self, client_id: int | None) -> list[str]:
        """The overlay layers a page has chosen (what its operator sees of mWORD once a blind arm,
        if one is on now, has ended)."""
        with self._lock:
            page = self.pages.get(client_id) if client_id is not None else None
        if page is None:
            return []
        chosen = page.saved_layers or {name: bool(box.value) for name, box in page.panel.layers.items()}
        return [name for name, on in chosen.items() if on]

    def _keep_blind(self, page: Page, blind: bool) -> None:
        """Switch a page's layers off for a blind arm and give them back after it."""
        boxes = page.panel.layers
        if blind and page.saved_layers is None:
            page.saved_layers = {name: bool(box.value) for name, box in boxes.items()}
            for box in boxes.values():
                if box.value:
                    box.value = False  # type: ignore[misc]  # viser's stub marks it read-only; it is not
        elif not blind and page.saved_layers is not None:
            for name, value in page.saved_layers.items():
                if boxes[name].value != value:
                    boxes[name].value = value  # type: ignore[misc]
            page.saved_layers = None

    def drop(self, client_id: int) -> None:
        with self._lock:
            self.pages.pop(client_id, None)

    def _view(self, page: Page, snap: ConsoleSnapshot) -> PanelView:
        trial, config = snap.engine.trial, snap.engine.config
        busy = snap.engine.busy
        viewer = page.client.client_id
        facts = status.StatusFacts(
            viewer=viewer,
            controller=snap.controller,
            robot=snap.robot_state,
            moving_s=None if snap.moving_since is None else time.monotonic() - snap.moving_since,
            busy=busy,
            actor=snap.actor,
            step=trial.steps if trial else None,
            max_steps=config.stop.max_steps,
            relative=trial.relative[-1] if trial and trial.relative else None,
            target=config.stop.target_relative_coverage,
            stop=trial.stop if trial else None,
            estop=snap.estopped,
            stage=stage_of(snap),
            message=snap.messages.get(viewer),
            controller_name=snap.controller_name,
            study=snap.study,
            blind=snap.blind,
            pair_next=snap.pair_next,
            refusal=snap.plan_check.reason
            if snap.plan_check is not None and not snap.plan_check.allowed and snap.actor == HUMAN
            else None,
        )
        # viser renders markdown's raw HTML unsanitised: messages (which may quote client input) are escaped
        text = status.strip(facts) + (
            f"  \n<small>{html.escape(facts.message)}</small>" if facts.message else ""
        )
        return PanelView(
            banner=status.banner(facts),
            status=text,
            steps_table=STEPS_HEADER + "\n" + "\n".join(snap.rows[-10:]) if snap.rows else "",
            settings=snap.settings,
            auto_run=snap.auto_run,
            controlling=snap.controller == viewer,
            someone_controls=snap.controller is not None,
            busy=busy is not None,
            estop=snap.estopped,
            can_execute=busy is None
            and not snap.estopped
            and snap.plan is not None
            and (snap.plan_check is None or snap.plan_check.allowed or snap.actor != HUMAN)
            and trial is not None
            and trial.stop is None,
            can_finish=busy is None and trial is not None and trial.stop is None,
            blind=snap.blind,
            trial_running=trial is not None and trial.stop is None,
        )

    def refresh(self) -> None:
        """Show every page the state as it is now (callbacks, the worker and the frame loop all
        call this; one at a time, so a page never gets two interleaved views)."""
        with self._refreshing:
            snap = self.snapshot()
            with self._lock:
                pages = list(self.pages.values())
            trial = snap.engine.trial
            actor = trial.policy if trial else None
            rule = snap.engine.config.stop  # the running trial's own, not the panel's next one

            def curves(
                values: Sequence[float | None], pair_values: Sequence[Sequence[float | None]]
            ) -> list[plots.Curve]:
                """This trial's values and the shown pair's arms, in the image's colours."""
                pairs = list(zip(snap.pair_actors, pair_values, strict=True))
                return plots.trial_curves(actor, values, pairs)

            rc = plots.content(
                curves(trial.relative if trial else (), snap.pair_arms),
                rule.max_steps,
                rule.target_relative_coverage,
            )
            heights = plots.content(curves(trial.heights if trial else (), snap.pair_heights), rule.max_steps)
            for page in pages:
                self._keep_blind(page, snap.blind)
                page.panel.show(self._view(page, snap))
                page.panel.show_plot(page.panel.plot, rc)
                page.panel.show_plot(page.panel.height_plot, heights)
                page.panel.update(page.pair_table, "content", snap.pair_table or PAIR_INTRO)
                observer = snap.controller != page.client.client_id
                for handle in (page.pair_order, page.pair_button):
                    page.panel.update(
                        handle, "disabled", observer or snap.engine.busy is not None or snap.estopped
                    )

    @staticmethod
    def marks(snap: ConsoleSnapshot) -> Marks:
        observation = None if snap.engine.busy else snap.engine.last
        proposal = snap.proposal if snap.actor != HUMAN else None
        return Marks(
            observation,
            snap.actor,
            snap.pending,
            snap.second,
            snap.planned,
            proposal,
            snap.plan_check,
            snap.reach,
        )

    def send_frame(self, image: np.ndarray) -> int:
        """Compose and send the frame to every page whose picture changed; returns pages sent. In a
        blind arm no mWORD layer is drawn, whatever a page's boxes say (a page cannot ask for one)."""
        snap = self.snapshot()
        marks = self.marks(snap)
        with self._lock:
            pages = list(self.pages.values())
        composed: dict[tuple, bytes] = {}  # one JPEG per distinct picture, for every page showing it
        sent = 0
        drawn = (
            id(marks.observation),
            marks.actor,
            marks.pending,
            marks.second,
            marks.planned,
            marks.proposal,
            marks.plan_check,
            id(marks.reach),
        )
        for page in pages:
            flags = {name: bool(box.value) and not snap.blind for name, box in page.panel.layers.items()}
            flags["reach"] = bool(page.panel.reach.value)  # the robot's limits: shown in a blind arm too
            key = (*drawn, tuple(flags.items()))
            if page.last_image is image and page.last_marks == key:
                continue
            if key not in composed:
                composed[key] = encode_jpeg(self.picture.compose(image, marks, flags))
            self.frames.send(page.image, composed[key])
            page.last_image, page.last_marks = image, key
            sent += 1
        return sent
