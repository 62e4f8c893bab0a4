"""One self-contained HTML file of one or more sessions: every step's frame (overlay and actor
drawn) embedded, a large step slider, play/pause, the per-step facts and an SVG rC plot with
axis titles, legend, target line and a cursor on the current step; no server, no network.

Session text (policy names, messages) is data, never markup: it travels as JSON inside
<script type="application/json"> with every "<" written "\\u003c" (so no text can close the
script element or open a comment in it) and is put on the page with textContent only.
"""

from __future__ import annotations

import base64
import json
from pathlib import Path

import numpy as np

from robot.image_files import encode_image

from ..evaluation.results import recorded_stop_rule
from ..session import SessionError, load_session
from .steps import relatives, render_step, session_config, session_title
from .viewer import hex_colour


def _jpeg_data_uri(image: np.ndarray) -> str:
    data = encode_image(image, ".jpg", "an exported frame", quality=85)
    return "data:image/jpeg;base64," + base64.b64encode(data).decode("ascii")


def script_json(value: object) -> str:
    """JSON safe inside a <script> element: every "<" (and ">", "&") written as its \\u escape, so
    no session text can close the element ("</script>") or open an HTML comment ("<!--") in it,
    and the text stays valid JSON that parses back to itself. Outside strings JSON has no "<"."""
    return json.dumps(value).replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def export_html(folders: list[Path], out: Path) -> Path:
    """Write the page as it goes: one step's frame is rendered, encoded and written before the
    next is read, so memory stays that of one frame whatever the session's length."""
    sessions = [load_session(folder) for folder in folders]
    for session in sessions:
        if not session.steps:
            raise SessionError(f"{session.folder}: the session has no steps yet")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    head, tail = TEMPLATE.split("__DATA__")
    try:
        with open(out, "w", encoding="utf-8") as page:
            page.write(head + "[")
            for k, session in enumerate(sessions):
                page.write(("," if k else "") + '{"frames":[')
                config, captions = session_config(session), []
                for i in range(len(session.steps)):
                    step = render_step(session, i, config)
                    page.write(("," if i else "") + script_json(_jpeg_data_uri(step.image)))
                    captions.append(step.text)
                rest = {
                    "title": session_title(session),
                    "colour": hex_colour(session.header.policy),
                    "captions": captions,
                    "relatives": relatives(session),
                    "target": recorded_stop_rule(session.header)[0],
                }
                page.write("]" + "".join(f",{script_json(key)}:{script_json(v)}" for key, v in rest.items()))
                page.write("}")
            page.write("]" + tail)
    except BaseException:
        out.unlink(missing_ok=True)  # no half page left behind
        raise
    return out


TEMPLATE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>mword session replay</title>
<meta http-equiv="Content-Security-Policy"
 content="default-src 'none'; img-src data:; style-src 'unsafe-inline'; script-src 'unsafe-inline'">
<style>
 body { font-family: system-ui, sans-serif; margin: 1em 1.5em; color: #222; }
 .row { display: flex; gap: 1em; }
 .column { flex: 1 1 0; min-width: 0; }
 .column img { width: 100%; max-height: 72vh; object-fit: contain; border: 1px solid #ccc; background: #333; }
 .caption { font-size: 0.9em; min-height: 2.6em; }
 .controls { margin: 0.6em 0; display: flex; gap: 0.8em; align-items: center; }
 .controls input[type=range] { flex: 1; height: 2em; }
 button { font-size: 1em; padding: 0.3em 0.9em; }
 svg { background: #fafafa; border: 1px solid #ddd; width: 100%; max-width: 900px; height: auto; }
</style></head>
<body>
<script type="application/json" id="data">__DATA__</script>
<div class="controls">
 <button id="play">▶ play</button>
 <button id="previous">◀</button>
 <input id="step" type="range" min="0" value="0" aria-label="step">
 <button id="next">▶|</button>
 <span id="label">step 0</span>
</div>
<div class="row" id="columns"></div>
<svg id="plot" viewBox="0 0 900 300"></svg>
<script>
const columns = JSON.parse(document.getElementById("data").textContent);
const longest = Math.max(...columns.map(c => c.frames.length));
const slider = document.getElementById("step");
slider.max = longest - 1;
const container = document.getElementById("columns");
columns.forEach((column, k) => {
  const div = document.createElement("div");
  div.className = "column";
  const title = document.createElement("h3");
  title.style.color = column.colour;
  title.textContent = column.title;
  const img = document.createElement("img");
  img.id = "frame-" + k; img.alt = "step frame";
  const caption = document.createElement("div");
  caption.className = "caption"; caption.id = "caption-" + k;
  div.append(title, img, caption);
  container.appendChild(div);
});
const NS = "http://www.w3.org/2000/svg", svg = document.getElementById("plot");
const W = 900, H = 300, L = 50, R = 20, T = 12 + 16 * columns.length, B = 40, last = Math.max(1, longest - 1);
const px = i => L + i / last * (W - L - R), py = r => H - B - Math.min(r, 1.05) / 1.05 * (H - T - B);
function add(tag, attrs, text) {
  const e = document.createElementNS(NS, tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (text !== undefined) e.textContent = text;
  svg.appendChild(e); return e;
}
for (let y = 0; y <= 1.0001; y += 0.25) {
  add("line", {x1: L, x2: W - R, y1: py(y), y2: py(y), stroke: "#ddd"});
  add("text", {x: L - 6, y: py(y) + 4, "font-size": 11, "text-anchor": "end"}, y.toFixed(2));
}
for (let i = 0; i <= last; i += Math.max(1, Math.ceil(last / 12))) {
  add("text", {x: px(i), y: H - B + 16, "font-size": 11, "text-anchor": "middle"}, String(i));
}
add("text", {x: (L + W - R) / 2, y: H - 6, "font-size": 12, "text-anchor": "middle"}, "step");
const middle = (T + H - B) / 2;
add("text", {x: 14, y: middle, "font-size": 12, transform: `rotate(-90 14 ${middle})`}, "rC");
const target = columns[0].target;
add("line", {x1: L, x2: W - R, y1: py(target), y2: py(target), stroke: "#888", "stroke-dasharray": "4 3"});
add("text", {x: W - R, y: py(target) - 4, "font-size": 10, "text-anchor": "end"}, "target " + target);
columns.forEach((column, k) => {
  add("polyline", {fill: "none", stroke: column.colour, "stroke-width": 2, "stroke-dasharray": k ? "6 4" : "",
    points: column.relatives.map((r, i) => `${px(i)},${py(r)}`).join(" ")});
  add("text", {x: L + 8, y: 14 + 16 * k, "font-size": 12, fill: column.colour},
      (k ? "- - " : "— ") + column.title);
});
const cursor = add("line", {x1: L, x2: L, y1: T, y2: H - B, stroke: "#000", "stroke-width": 1.5,
                             id: "cursor"});
function show(step) {
  slider.value = step;
  document.getElementById("label").textContent = `step ${step} of ${longest - 1}`;
  cursor.setAttribute("x1", px(step)); cursor.setAttribute("x2", px(step));
  columns.forEach((column, k) => {
    const i = Math.min(step, column.frames.length - 1);
    document.getElementById("frame-" + k).src = column.frames[i];
    document.getElementById("caption-" + k).textContent =
      (step > i ? `finished at step ${i} · ` : "") + column.captions[i];
  });
}
let timer = null;
const play = document.getElementById("play");
play.onclick = () => {
  if (timer) { clearInterval(timer); timer = null; play.textContent = "▶ play"; return; }
  play.textContent = "❚❚ pause";
  timer = setInterval(() => {
    const next = Number(slider.value) + 1;
    if (next > longest - 1) { play.onclick(); return; }
    show(next);
  }, 800);
};
slider.addEventListener("input", () => show(Number(slider.value)));
document.getElementById("previous").onclick = () => show(Math.max(0, Number(slider.value) - 1));
document.getElementById("next").onclick = () => show(Math.min(longest - 1, Number(slider.value) + 1));
show(0);
</script>
</body></html>
"""
