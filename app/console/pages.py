"""Every connected page: its panel, its own copy of the live image, its view; building them on
connect, wiring their callbacks to the console, and showing each the state as it is now."""

from __future__ import annotations

import html
import logging
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
import viser

from ..policies import HUMAN, available_policies
from . import status
from .control import BadMessage, check_before_cast
from .panel import SETTINGS, ClientPanel, PanelView
from .picture import Marks, Picture
from .settings import NUMBERS, check_sent
from .view import fit, keep_flat

if TYPE_CHECKING:
    from .console import Console

log = logging.getLogger("mword.console")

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
    last_image: np.ndarray | None = None  # the frame last sent, and what was drawn on it
    last_marks: tuple = ()


class Pages:
    def __init__(self, console: Console) -> None:
        self.console = console
        self.pages: dict[int, Page] = {}
        self.picture = Picture()
        self._lock = threading.Lock()
        self._refreshing = threading.RLock()
        self._ticked = 0.0

    def connect(self, client: viser.ClientHandle) -> None:
        c = self.console
        panel = ClientPanel(client, c.state.settings, c.actors, c.ops.sim)
        blank = np.zeros((c.layout.height, c.layout.width, 3), np.uint8)
        image = c.layout.add_image(client.scene, 0, blank)
        with panel.pair_folder:
            order = client.gui.add_dropdown("Order", PAIR_ORDERS, initial_value=f"{HUMAN} → mword")
            button = client.gui.add_button("Start pair / next arm", color="blue")
            table = client.gui.add_markdown(
                "_Two arms on the same task and seed, each from the same initial "
                "state. An arm ends at the stop rule or when you press the button._"
            )
        page = Page(client, panel, image, order, table)
        guard = c.guard
        panel.estop.on_click(guard(c.estop, needs_control=False))
        panel.release_estop.on_click(guard(c.release_estop))
        panel.take.on_click(guard(c.take_control, needs_control=False))
        panel.release.on_click(guard(c.release_control))
        panel.start.on_click(guard(c.start_trial))
        panel.execute.on_click(guard(c.execute))
        panel.enter.on_trigger(guard(c.execute))
        panel.cancel.on_click(guard(c.clicks.cancel))
        panel.escape.on_trigger(guard(c.clicks.cancel))
        panel.capture.on_click(guard(c.capture))
        panel.auto.on_update(guard(c.set_auto, revert=lambda e: panel.revert_auto(c.state.auto_run)))
        button.on_click(guard(lambda e: c.pair_next(e, str(order.value))))
        for name in SETTINGS:
            panel.inputs[name].on_update(
                guard(
                    lambda event, name=name: self._edit(name, event),
                    revert=lambda event, name=name: panel.revert(name, c.state.settings.values()[name]),
                )
            )
        check_before_cast(
            client,
            {name: panel.inputs[name] for name in NUMBERS},
            check_sent,
            lambda name, error: self._refused(client, error),
        )
        for box in panel.layers.values():
            box.on_update(lambda _: None)  # read per frame: the page's own view
        panel.reset_view.on_click(lambda event: fit(client, c.layout))
        image.on_click(c.clicks.on_click)
        keep_flat(client, c.layout)
        with self._lock:
            self.pages[client.client_id] = page
        self.refresh()

    def _refused(self, client: viser.ClientHandle, error: BadMessage) -> None:
        """A number the page sent with the wrong type (on viser's event loop: the status line
        follows at the frame loop's next refresh, which takes locks the loop must not wait on)."""
        log.warning("bad message from client %s: %s", client.client_id, error)
        self.console.notify(client, "Bad input", str(error), "red")

    def _edit(self, name: str, event: Any) -> None:
        c = self.console
        if c.worker.slot.busy:
            raise BadMessage(f"{name} cannot change while {c.worker.slot.what}")
        with c.lock:
            c.state.settings.set(name, event.target.value, c.actors)
            if name == "actor":
                c.state.clear_clicks()
        if name == "actor":
            c.ops.update_proposal()

    def drop(self, client_id: int) -> None:
        with self._lock:
            self.pages.pop(client_id, None)

    def _view(self, page: Page) -> PanelView:
        c, state = self.console, self.console.state
        trial, engine = c.engine.trial, c.engine
        busy = c.worker.slot.what
        stage = "start"
        if trial is not None and trial.stop_reason:
            stage = "stopped"
        elif trial is not None:
            stage = (
                "policy"
                if state.settings.actor != HUMAN
                else "ready"
                if state.planned
                else "second"
                if state.pending
                else "first"
            )
        facts = status.StatusFacts(
            viewer=page.client.client_id,
            controller=c.control.holder,
            robot=c.rig.robot.state(),
            moving_s=None if state.moving_since is None else time.monotonic() - state.moving_since,
            busy=busy,
            actor=state.settings.actor,
            step=trial.steps if trial else None,
            max_steps=engine.config.stop.max_steps,
            relative=engine.relative(trial.coverages[-1]) if trial and trial.coverages else None,
            target=engine.config.stop.target_relative_coverage,
            stop_reason=trial.stop_reason if trial else None,
            estop=c.ops.estopped,
            stage=stage,
            message=c.messages.get(page.client.client_id),
        )
        # viser renders markdown's raw HTML unsanitised: messages (which may quote client input) are escaped
        text = status.strip(facts) + (
            f"  \n<small>{html.escape(facts.message)}</small>" if facts.message else ""
        )
        plan = state.planned if state.settings.actor == HUMAN else state.proposal
        return PanelView(
            banner=status.banner(facts),
            status=text,
            steps_table=STEPS_HEADER + "\n" + "\n".join(state.rows[-10:]) if state.rows else "",
            settings=state.settings.values(),
            auto_run=state.auto_run,
            controlling=c.control.holds(page.client.client_id),
            someone_controls=c.control.holder is not None,
            busy=busy is not None,
            estop=c.ops.estopped,
            can_execute=busy is None
            and not c.ops.estopped
            and plan is not None
            and trial is not None
            and not trial.stop_reason,
        )

    def refresh(self) -> None:
        """Show every page the state as it is now (callbacks, the worker and the frame loop all
        call this; one at a time, so a page never gets two interleaved views)."""
        with self._refreshing:
            self._refresh()

    def _refresh(self) -> None:
        c = self.console
        with self._lock:
            pages = list(self.pages.values())
        trial = c.engine.trial
        current = [c.engine.relative(v) or 0.0 for v in trial.coverages] if trial else []
        arms = tuple(arm.relative for arm in c.state.pair.arms) if c.state.pair else ()
        data = ClientPanel.series_data(current, c.state.settings.max_steps, c.state.settings.target_rc, arms)
        for page in pages:
            page.panel.show(self._view(page))
            page.panel.plot_data(data)
            if c.state.pair is not None and c.state.pair.arms:
                page.panel.update(page.pair_table, "content", c.state.pair.table_markdown())

    def marks(self) -> Marks:
        c, state = self.console, self.console.state
        with c.lock:
            observation = None if c.worker.slot.busy else c.engine.last
            proposal = state.proposal if state.settings.actor != HUMAN else None
            return Marks(
                observation, state.settings.actor, state.pending, state.second, state.planned, proposal
            )

    def send_frame(self, image: np.ndarray) -> int:
        """Compose and send the frame to every page whose picture changed; returns pages sent."""
        marks = self.marks()
        with self._lock:
            pages = list(self.pages.values())
        composed: dict[tuple, np.ndarray] = {}
        sent = 0
        drawn = (
            id(marks.observation),
            marks.actor,
            marks.pending,
            marks.second,
            marks.planned,
            marks.proposal,
        )
        for page in pages:
            flags = {name: bool(box.value) for name, box in page.panel.layers.items()}
            key = (*drawn, tuple(flags.items()))
            if page.last_image is image and page.last_marks == key:
                continue
            if key not in composed:
                composed[key] = cv2.cvtColor(self.picture.compose(image, marks, flags), cv2.COLOR_BGR2RGB)
            page.image.image = composed[key]
            page.last_image, page.last_marks = image, key
            sent += 1
        now = time.monotonic()
        period = 0.2 if self.console.state.moving_since is not None else 0.5  # "moving 1.4 s" counts up
        if now - self._ticked > period:
            self._ticked = now
            self.console.watch_robot()
            self.refresh()
        return sent
