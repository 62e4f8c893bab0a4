"""The replay viewer: a viser page per client, sessions side by side as large as the window
allows (the console's 2D view), each page with its own step, play/pause, captions and the rC
plot with a cursor on the current step."""

from __future__ import annotations

import html
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import viser
import viser.uplot

from perception.overlay import actor_colour

from ..console.gate import start_server
from ..console.view import ImageLayout, fit, keep_flat
from ..session import Session, SessionError, load_session
from .steps import image_size, relatives, render_step, session_config, session_title

PLAY_PERIOD_S = 0.8
CACHED_STEPS = 64  # rendered steps kept, all sessions together (each at most a frame's size)


def plain_text(text: str) -> str:
    """Session text as HTML that shows it as typed: escaped, and in an HTML block rather than
    markdown, so `![x](http://…)` in a session is text and no image is ever fetched."""
    return f'<span style="white-space: pre-wrap">{html.escape(text)}</span>'


def hex_colour(actor: str) -> str:
    b, g, r = actor_colour(actor)
    return f"#{r:02x}{g:02x}{b:02x}"


def plot_series(sessions: list[Session], current: int) -> tuple[np.ndarray, ...]:
    longest = max(len(s.steps) for s in sessions)
    columns = [np.arange(longest, dtype=float)]
    for session in sessions:
        values = relatives(session)
        columns.append(np.array(values + [np.nan] * (longest - len(values)), float))
    cursor = np.full(longest, np.nan)
    cursor[min(current, longest - 1)] = 1.02
    return (*columns, cursor)


@dataclass
class ReplayPage:
    client: viser.ClientHandle
    images: list[viser.ImageHandle]
    slider: Any
    playing: Any
    captions: list[Any]
    plot: Any
    step: int = -1


class ReplayViewer:
    def __init__(
        self, folders: list[Path], host: str = "127.0.0.1", port: int = 8081, token: str | None = None
    ) -> None:
        self.sessions = [load_session(folder) for folder in folders]
        for session, folder in zip(self.sessions, folders, strict=True):
            if not session.steps:
                raise SessionError(f"{folder}: the session has no steps yet")
        self.configs = [session_config(s) for s in self.sessions]
        width, height = [image_size(s) for s in self.sessions][0]  # every header checked
        self.layout = ImageLayout(width, height, len(self.sessions))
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
                step = render_step(self.sessions[k], index, self.configs[k])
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
        playing = gui.add_checkbox("Play", False, hint=f"advance one step every {PLAY_PERIOD_S} s")
        captions = []
        for session in self.sessions:
            colour = hex_colour(session.header.policy)
            gui.add_html(f'<b style="color:{colour}">{html.escape(session_title(session))}</b>')
            captions.append(gui.add_html(""))
        series = [viser.uplot.Series(label="step")]
        series += [
            viser.uplot.Series(
                label=html.escape(session_title(s))[:32],
                width=2,
                stroke=hex_colour(s.header.policy),
                **({"dash": (6.0, 4.0)} if k else {}),
            )
            for k, s in enumerate(self.sessions)
        ]
        series.append(
            viser.uplot.Series(
                label="current step",
                stroke="#000000",
                width=0,
                points={"show": True, "size": 10, "fill": "#000000"},
            )
        )
        plot = gui.add_uplot(
            plot_series(self.sessions, 0),
            tuple(series),
            title="Relative coverage (rC) per step",
            aspect=1.6,
            scales={
                "x": viser.uplot.Scale(time=False, auto=True),
                "y": viser.uplot.Scale(auto=False, range=(0.0, 1.05)),
            },
            axes=(viser.uplot.Axis(label="step", incrs=(1, 2, 5, 10, 20, 50)), viser.uplot.Axis(label="rC")),
        )
        reset = gui.add_button("Reset view", color="gray")
        page = ReplayPage(client, images, slider, playing, captions, plot)
        slider.on_update(lambda event: self._stepped(event, page))
        reset.on_click(lambda _: fit(client, self.layout))
        keep_flat(client, self.layout)
        self.pages[client.client_id] = page
        self.show(page, 0)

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
            time.sleep(PLAY_PERIOD_S)
            for page in list(self.pages.values()):
                if page.playing.value:
                    if page.step >= self.longest - 1:
                        page.playing.value = False
                    else:
                        self.show(page, page.step + 1)

    def stop(self) -> None:
        self._running = False
        self.server.stop()
