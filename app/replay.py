"""Reviewing saved sessions: a viser page to scrub through one or more sessions side by side,
and a self-contained HTML export that opens without the server.

Step i shows frame i with mWORD's analysis of it (re-run on the stored frame with the session's
own config) and the action that was taken from it (recorded in step i + 1).
"""

from __future__ import annotations

import base64
import html
import json
import threading
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from perception import MwordConfig, OverlayLayers, PerceptionError, analyze, draw_overlay
from perception.errors import ConfigError
from perception.overlay import draw_arrow
from robot.image_files import read_image

from .session import Session, SessionError, load_session

ACTION_COLOUR = (0, 160, 255)


@dataclass
class ReplayStep:
    image: np.ndarray  # BGR, overlay drawn
    text: str


def session_config(session: Session) -> MwordConfig:
    try:
        return MwordConfig.from_dict(session.header.get("config", {}).get("mword", {}))
    except ConfigError:
        return MwordConfig()


def render_step(session: Session, index: int, config: MwordConfig, layers: OverlayLayers = OverlayLayers(action=False)) -> ReplayStep:
    step = session.steps[index]
    path = session.frame_path(step)
    if path is None:
        raise SessionError(f"{session.folder}: the frame of step {step.step} is missing or unreadable")
    image = read_image(path, cv2.IMREAD_COLOR)
    try:
        image = draw_overlay(image, analyze(image, config), layers)
    except PerceptionError:
        pass  # no cloth in view: show the frame as it was
    taken = session.steps[index + 1].pixels if index + 1 < len(session.steps) else None
    if taken:
        start, end = taken
        draw_arrow(image, start, end, ACTION_COLOUR, 3)
        cv2.circle(image, (int(start[0]), int(start[1])), 8, ACTION_COLOUR, -1, cv2.LINE_AA)
    relative = step.relative_coverage
    text = (f"step {step.step} of {len(session.steps) - 1} · coverage {step.coverage:.4f}"
            + (f" · rC {relative:.3f}" if relative is not None else ""))
    if taken:
        text += f" · next: {session.steps[index + 1].policy} push from ({start[0]:.0f}, {start[1]:.0f})"
    return ReplayStep(image, text)


def session_title(session: Session) -> str:
    header = session.header
    where = f"{header.get('task')} seed {header.get('seed')}" if header.get("task") else header.get("backend", "")
    return f"{header.get('policy')} · {where} · {header.get('id')}"


class ReplayViewer:
    """A viser page: one image per session, a step slider, captions and the rC plot."""

    def __init__(self, folders: list[Path], host: str = "127.0.0.1", port: int = 8081) -> None:
        import viser
        import viser.uplot

        self.sessions = [load_session(folder) for folder in folders]
        for session, folder in zip(self.sessions, folders):
            if not session.steps:
                raise SessionError(f"{folder}: the session has no steps yet")
        self.configs = [session_config(s) for s in self.sessions]
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.lock = threading.Lock()
        self.images = []
        for k, session in enumerate(self.sessions):
            first = render_step(session, 0, self.configs[k]).image
            height, width = first.shape[:2]
            self.images.append(self.server.scene.add_image(
                f"/session_{k}", cv2.cvtColor(first, cv2.COLOR_BGR2RGB), 1.0, height / width, format="jpeg",
                jpeg_quality=85, wxyz=(0.0, 1.0, 0.0, 0.0), position=(1.08 * k, 0.0, 0.0),
                cast_shadow=False, receive_shadow=False))
        longest = max(len(s.steps) for s in self.sessions)
        gui = self.server.gui
        self.slider = gui.add_slider("Step", 0, max(1, longest - 1), 1, 0, disabled=longest < 2)
        self.captions = [gui.add_markdown("") for _ in self.sessions]
        colours = ["blue", "orange", "green", "red"]
        self.plot = gui.add_uplot(
            (np.arange(longest, dtype=float), *[self._relatives(s, longest) for s in self.sessions]),
            (viser.uplot.Series(label="step"), *[
                viser.uplot.Series(label=session_title(s)[:40], stroke=colours[k % 4], width=2)
                for k, s in enumerate(self.sessions)]),
            title="Relative coverage per step", aspect=1.6)
        self.slider.on_update(lambda _: self.show(int(self.slider.value)))
        self.server.on_client_connect(self._top_down)
        self.current = -1
        self.show(0)

    @staticmethod
    def _relatives(session: Session, length: int) -> np.ndarray:
        values = [s.relative_coverage or 0.0 for s in session.steps]
        return np.array(values + [values[-1]] * (length - len(values)), float)

    def _top_down(self, client) -> None:
        centre = 1.08 * (len(self.sessions) - 1) / 2
        with client.atomic():
            client.camera.up_direction = (0.0, 1.0, 0.0)
            client.camera.position = (centre, 0.0, 0.72 * max(1, len(self.sessions) * 0.9))
            client.camera.look_at = (centre, 0.0, 0.0)

    def show(self, index: int) -> None:
        with self.lock:
            for k, session in enumerate(self.sessions):
                step = render_step(session, min(index, len(session.steps) - 1), self.configs[k])
                self.images[k].image = cv2.cvtColor(step.image, cv2.COLOR_BGR2RGB)
                self.captions[k].content = f"**{html.escape(session_title(session))}**  \n{step.text}"
            self.current = index

    def stop(self) -> None:
        self.server.stop()


def _jpeg_data_uri(image: np.ndarray) -> str:
    ok, encoded = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 85])
    if not ok:
        raise SessionError("could not encode a frame as JPEG")
    return "data:image/jpeg;base64," + base64.b64encode(encoded.tobytes()).decode("ascii")


def export_html(folders: list[Path], out: Path) -> Path:
    """One self-contained HTML file: every step's frame (overlay drawn) embedded, a step slider,
    captions and an SVG plot of relative coverage; no server, no network."""
    sessions = [load_session(folder) for folder in folders]
    columns = []
    for session in sessions:
        config = session_config(session)
        steps = [render_step(session, i, config) for i in range(len(session.steps))]
        relatives = [s.relative_coverage or 0.0 for s in session.steps]
        columns.append({"title": session_title(session), "frames": [_jpeg_data_uri(s.image) for s in steps],
                        "captions": [s.text for s in steps], "relatives": relatives})
    longest = max(len(c["frames"]) for c in columns)
    page = TEMPLATE.replace("__DATA__", json.dumps(columns)).replace("__LONGEST__", str(longest - 1))
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(page, encoding="utf-8")
    return out


TEMPLATE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>mword session replay</title>
<style>
 body { font-family: system-ui, sans-serif; margin: 1.5em; color: #222; }
 .row { display: flex; gap: 1.5em; flex-wrap: wrap; }
 .column { flex: 1 1 360px; max-width: 720px; }
 .column img { width: 100%; border: 1px solid #ccc; }
 .caption { font-size: 0.9em; min-height: 2.6em; }
 .controls { margin: 1em 0; display: flex; gap: 0.8em; align-items: center; }
 svg { background: #fafafa; border: 1px solid #ddd; }
</style></head>
<body>
<h1>Session replay</h1>
<div class="controls">
 <button id="previous">◀ previous</button>
 <input id="step" type="range" min="0" max="__LONGEST__" value="0">
 <button id="next">next ▶</button>
 <span id="label">step 0</span>
</div>
<div class="row" id="columns"></div>
<h2>Relative coverage per step</h2>
<svg id="plot" width="640" height="260" viewBox="0 0 640 260"></svg>
<script>
const columns = __DATA__;
const colours = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728"];
const container = document.getElementById("columns");
columns.forEach((column, k) => {
  const div = document.createElement("div");
  div.className = "column";
  div.innerHTML = `<h3 style="color:${colours[k % 4]}"></h3><img id="frame-${k}" alt="step frame"><div class="caption" id="caption-${k}"></div>`;
  div.querySelector("h3").textContent = column.title;
  container.appendChild(div);
});
function show(step) {
  document.getElementById("step").value = step;
  document.getElementById("label").textContent = "step " + step;
  columns.forEach((column, k) => {
    const i = Math.min(step, column.frames.length - 1);
    document.getElementById("frame-" + k).src = column.frames[i];
    document.getElementById("caption-" + k).textContent = column.captions[i];
  });
}
const slider = document.getElementById("step");
slider.addEventListener("input", () => show(Number(slider.value)));
document.getElementById("previous").onclick = () => show(Math.max(0, Number(slider.value) - 1));
document.getElementById("next").onclick = () => show(Math.min(Number(slider.max), Number(slider.value) + 1));
const svg = document.getElementById("plot"), W = 640, H = 260, pad = 30, last = Math.max(1, Number(slider.max));
let marks = "";
for (let y = 0; y <= 1.0001; y += 0.25) {
  const py = H - pad - y * (H - 2 * pad);
  marks += `<line x1="${pad}" x2="${W - pad}" y1="${py}" y2="${py}" stroke="#ddd"/><text x="2" y="${py + 4}" font-size="10">${y.toFixed(2)}</text>`;
}
columns.forEach((column, k) => {
  const points = column.relatives.map((r, i) => `${pad + i / last * (W - 2 * pad)},${H - pad - Math.min(r, 1.05) * (H - 2 * pad)}`).join(" ");
  marks += `<polyline fill="none" stroke="${colours[k % 4]}" stroke-width="2" points="${points}"/>`;
});
svg.innerHTML = marks;
show(0);
</script>
</body></html>
"""
