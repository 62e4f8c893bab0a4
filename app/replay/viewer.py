"""The replay viewer: a viser page per client, sessions side by side as large as the window
allows (the console's 2D view), cropped to the cloth, each page with its own step and playback as
in the viewers people know (Foxglove, rerun): Space plays and pauses, ←/→ step, a speed choice,
and beside the images the rC plot with a vertical cursor on the current step.

Keys are viser commands (`GuiApi.add_command` with a hotkey, viser ≥ 1.1): they work anywhere on
the page except while typing in a text field, and are listed in viser's command palette
(Ctrl/Cmd+K). The ◀ / ▶ / ▶| buttons do the same.
"""

from __future__ import annotations

import html
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import viser
import viser.uplot
from viser._messages import HotkeyKey

from perception.overlay import actor_colour

from ..console.gate import start_server
from ..console.view import ImageLayout, fit, keep_flat
from ..evaluation.results import recorded_stop_rule
from ..session import Session, SessionError, load_session
from .steps import (
    crop_box,
    image_size,
    relatives,
    render_step,
    series_label,
    session_config,
    session_title,
)

PLAY_PERIOD_S = 0.8  # a step's time on screen at 1×
SPEEDS = {"0.25×": 0.25, "0.5×": 0.5, "1×": 1.0, "2×": 2.0, "4×": 4.0}
BACK, PLAY, PAUSE, FORWARD = "◀ step", "▶ play", "❚❚ pause", "step ▶"
CACHED_STEPS = 64  # rendered steps kept, all sessions together (each at most a frame's size)


def plain_text(text: str) -> str:
    """Session text as HTML that shows it as typed: escaped, and in an HTML block rather than
    markdown, so `![x](http://…)` in a session is text and no image is ever fetched."""
    return f'<span style="white-space: pre-wrap">{html.escape(text)}</span>'


def hex_colour(actor: str) -> str:
    b, g, r = actor_colour(actor)
    return f"#{r:02x}{g:02x}{b:02x}"


def y_range(sessions: list[Session]) -> tuple[float, float]:
    """The rC axis fitted to the data and the target (the values of a trial sit within a few
    tenths of 1, which a fixed 0–1.05 axis flattens into one line)."""
    values = [v for s in sessions for v in relatives(s)] + [recorded_stop_rule(sessions[0].header)[0]]
    low, high = min(values), max(values)
    pad = max(0.01, 0.08 * (high - low))
    return float(np.floor((low - pad) * 100) / 100), float(np.ceil((high + pad) * 100) / 100)


def plot_series(sessions: list[Session], current: int) -> tuple[np.ndarray, ...]:
    """The plot's columns: x (steps), each session's rC, the target, and the cursor — a vertical
    line at the current step, drawn as two points at one x (the step appears twice in x, each
    series repeating its value there, so uPlot's aligned data can hold it)."""
    longest = max(len(s.steps) for s in sessions)
    current = min(current, longest - 1)
    repeat = np.r_[np.arange(current + 1), current, np.arange(current + 1, longest)]
    columns = [repeat.astype(float)]
    for session in sessions:
        values = relatives(session)
        padded = np.array(values + [np.nan] * (longest - len(values)), float)
        columns.append(padded[repeat])
    columns.append(np.full(len(repeat), recorded_stop_rule(sessions[0].header)[0]))
    cursor = np.full(len(repeat), np.nan)
    cursor[current], cursor[current + 1] = y_range(sessions)
    return (*columns, cursor)


@dataclass
class ReplayPage:
    client: viser.ClientHandle
    images: list[viser.ImageHandle]
    slider: Any
    buttons: Any
    speed: Any
    captions: list[Any]
    plot: Any
    step: int = -1
    playing: bool = False
    due: float = 0.0  # monotonic time of the next step while playing


class ReplayViewer:
    def __init__(
        self, folders: list[Path], host: str = "127.0.0.1", port: int = 8081, token: str | None = None
    ) -> None:
        self.sessions = [load_session(folder) for folder in folders]
        for session, folder in zip(self.sessions, folders, strict=True):
            if not session.steps:
                raise SessionError(f"{folder}: the session has no steps yet")
        self.configs = [session_config(s) for s in self.sessions]
        self.box = crop_box(self.sessions, self.configs)
        if self.box is None:
            width, height = image_size(self.sessions[0])  # every header checked
        else:
            width, height = self.box[2] - self.box[0], self.box[3] - self.box[1]
        self.layout = ImageLayout(width, height, len(self.sessions))
        self.y_range = y_range(self.sessions)
        self.longest = max(len(s.steps) for s in self.sessions)
        self._cache: OrderedDict[tuple[int, int], tuple[np.ndarray, str]] = OrderedDict()
        self._lock = threading.Lock()
        self.pages: dict[int, ReplayPage] = {}
        self.server = start_server(host, port, token)
        self.server.gui.configure_theme(
            control_width="large", dark_mode=False, show_logo=False, show_share_button=False
        )
        self.server.gui.main_panel.dock_right()
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)
        self._running = True
        self._player = threading.Thread(target=self._play_loop, name="replay-play", daemon=True)
        self._player.start()

    @property
    def current(self) -> int:
        """The step shown on the most recent page (tests)."""
        return max(self.pages.values(), key=lambda p: p.client.client_id).step if self.pages else -1

    def rendered(self, k: int, index: int) -> tuple[np.ndarray, str]:
        """Session k's step, rendered; the CACHED_STEPS most recent ones are kept, so scrubbing
        through a long session costs a few frames of memory, not all of them."""
        with self._lock:
            key = (k, index)
            if key in self._cache:
                self._cache.move_to_end(key)
            else:
                step = render_step(self.sessions[k], index, self.configs[k], self.box)
                self._cache[key] = (cv2.cvtColor(step.image, cv2.COLOR_BGR2RGB), step.text)
                if len(self._cache) > CACHED_STEPS:
                    self._cache.popitem(last=False)
            return self._cache[key]

    def _connect(self, client: viser.ClientHandle) -> None:
        gui = client.gui
        images = [
            self.layout.add_image(client.scene, k, self.rendered(k, 0)[0], quality=88)
            for k in range(len(self.sessions))
        ]
        slider = gui.add_slider("Step", 0, max(1, self.longest - 1), 1, 0, disabled=self.longest < 2)
        buttons = gui.add_button_group("Playback", (BACK, PLAY, FORWARD))
        speed = gui.add_dropdown(
            "Speed", tuple(SPEEDS), initial_value="1×", hint=f"1×: one step every {PLAY_PERIOD_S} s"
        )
        gui.add_markdown("Keys: **Space** play / pause · **←** / **→** step · Ctrl/Cmd+K lists them")
        plot = self._add_plot(gui)
        captions = []
        for session in self.sessions:
            colour = hex_colour(session.header.policy)
            gui.add_html(f'<b style="color:{colour}">{html.escape(session_title(session))}</b>')
            captions.append(gui.add_html(""))
        reset = gui.add_button("Reset view", color="gray")
        page = ReplayPage(client, images, slider, buttons, speed, captions, plot)
        slider.on_update(lambda event: self._stepped(event, page))
        buttons.on_click(lambda event: self._pressed(page, event.target.value))
        keys: tuple[tuple[str, HotkeyKey, str], ...] = (
            ("Play / pause", "space", PLAY),
            ("Previous step", "arrowleft", BACK),
            ("Next step", "arrowright", FORWARD),
        )
        for label, key, action in keys:
            gui.add_command(label, hotkey=key).on_trigger(self._key(page, action))
        reset.on_click(lambda _: fit(client, self.layout))
        keep_flat(client, self.layout)
        self.pages[client.client_id] = page
        self.show(page, 0)

    def _add_plot(self, gui: Any) -> Any:
        series = [viser.uplot.Series(label="step")]
        series += [
            viser.uplot.Series(
                label=html.escape(series_label(s, self.sessions)),
                width=2,
                stroke=hex_colour(s.header.policy),
                **({"dash": (6.0, 4.0)} if k else {}),
            )
            for k, s in enumerate(self.sessions)
        ]
        target = recorded_stop_rule(self.sessions[0].header)[0]
        series.append(
            viser.uplot.Series(label=f"target rC {target:g}", stroke="#888888", width=1, dash=(3.0, 3.0))
        )
        series.append(viser.uplot.Series(label="current step", stroke="#000000", width=1.5))
        return gui.add_uplot(
            plot_series(self.sessions, 0),
            tuple(series),
            title="Relative coverage (rC) per step",
            aspect=1.4,
            scales={
                "x": viser.uplot.Scale(time=False, auto=True),
                "y": viser.uplot.Scale(auto=False, range=self.y_range),
            },
            axes=(viser.uplot.Axis(label="step", incrs=(1, 2, 5, 10, 20, 50)), viser.uplot.Axis(label="rC")),
        )

    def _key(self, page: ReplayPage, action: str) -> Callable[[Any], None]:
        return lambda _: self._pressed(page, action)

    def _pressed(self, page: ReplayPage, action: str) -> None:
        """A playback button or its key: step back or on (pausing), or play / pause."""
        if action == BACK:
            self._play(page, False)
            self.show(page, page.step - 1)
        elif action == FORWARD:
            self._play(page, False)
            self.show(page, page.step + 1)
        else:
            at_end = page.step >= self.longest - 1
            if not page.playing and at_end:
                self.show(page, 0)  # play again from the start, as a video player does
            self._play(page, not page.playing)

    def _play(self, page: ReplayPage, playing: bool) -> None:
        if playing == page.playing:
            return
        page.playing = playing
        page.due = time.monotonic() + self.period(page)
        page.buttons.options = (BACK, PAUSE if playing else PLAY, FORWARD)

    def period(self, page: ReplayPage) -> float:
        return PLAY_PERIOD_S / SPEEDS.get(str(page.speed.value), 1.0)

    def _stepped(self, event: Any, page: ReplayPage) -> None:
        if event.client_id is not None:  # not our own assignment in `show`
            self.show(page, int(page.slider.value))

    def _disconnect(self, client: viser.ClientHandle) -> None:
        self.pages.pop(client.client_id, None)

    def show(self, page: ReplayPage, index: int) -> None:
        index = max(0, min(index, self.longest - 1))
        for k, session in enumerate(self.sessions):
            if index < len(session.steps):
                image, text = self.rendered(k, index)
            else:  # this arm finished earlier: its last step, said so
                image, text = self.rendered(k, len(session.steps) - 1)
                text = f"finished at step {len(session.steps) - 1} · " + text
            page.images[k].image = image
            page.captions[k].content = plain_text(text)
        page.plot.data = plot_series(self.sessions, index)
        if int(page.slider.value) != index:
            page.slider.value = index
        page.step = index

    def _play_loop(self) -> None:
        while self._running:
            time.sleep(0.02)
            now = time.monotonic()
            for page in list(self.pages.values()):
                if page.playing and now >= page.due:
                    if page.step >= self.longest - 1:
                        self._play(page, False)
                    else:
                        page.due = now + self.period(page)
                        self.show(page, page.step + 1)

    def stop(self) -> None:
        self._running = False
        self.server.stop()
