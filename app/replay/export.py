"""One self-contained HTML file of one or more sessions, laid out as the viewer: every step's frame
(cropped to the cloth, mWORD's recorded decision and the actor drawn) filling the window's height,
beside them an SVG rC plot (axes fitted to the data, legend naming each session whole, target
line, a vertical cursor on the current step); a step slider, play/pause, speed, and the keys
Space, ←/→, Home/End; no server, no network.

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
from .steps import crop_box, relatives, render_step, series_label, session_config, session_title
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
    box = crop_box(sessions, [session_config(s) for s in sessions])
    head, tail = TEMPLATE.split("__DATA__")
    try:
        with open(out, "w", encoding="utf-8") as page:
            page.write(head + "[")
            for k, session in enumerate(sessions):
                page.write(("," if k else "") + '{"frames":[')
                config, captions = session_config(session), []
                for i in range(len(session.steps)):
                    step = render_step(session, i, config, box)
                    page.write(("," if i else "") + script_json(_jpeg_data_uri(step.image)))
                    captions.append(step.text)
                rest = {
                    "title": session_title(session),
                    "label": series_label(session, sessions),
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
 html, body { height: 100%; margin: 0; }
 body { font-family: system-ui, sans-serif; color: #222; display: flex; flex-direction: column; }
 .controls { padding: 0.4em 1em; display: flex; gap: 0.6em; align-items: center;
   border-bottom: 1px solid #ddd; }
 .controls input[type=range] { flex: 1; height: 1.6em; }
 .layout { flex: 1; min-height: 0; display: flex; gap: 1em; padding: 0.6em 1em; }
 .images { flex: 1 1 auto; min-width: 0; display: flex; gap: 0.8em; }
 .column { flex: 1 1 0; min-width: 0; display: flex; flex-direction: column; }
 .column h3 { margin: 0 0 0.3em; font-size: 0.95em; overflow-wrap: anywhere; }
 .column img { width: 100%; height: auto; max-height: calc(100vh - 9em); object-fit: contain;
   object-position: left top; }
 .caption { font-size: 0.85em; min-height: 2.6em; margin-top: 0.3em; }
 .side { flex: 0 0 clamp(270px, 27vw, 400px); overflow-y: auto; }
 .legend { list-style: none; padding: 0; margin: 0.4em 0; font-size: 0.85em; }
 .legend li { display: flex; gap: 0.5em; align-items: center; margin: 0.2em 0; overflow-wrap: anywhere; }
 .swatch { flex: 0 0 2.2em; height: 0; border-top-width: 3px; }
 .keys { font-size: 0.8em; color: #555; }
 button, select { font-size: 1em; padding: 0.25em 0.7em; }
 svg { background: #fafafa; border: 1px solid #ddd; width: 100%; height: auto; }
</style></head>
<body>
<script type="application/json" id="data">__DATA__</script>
<div class="controls">
 <button id="previous" title="previous step (←)">◀</button>
 <button id="play" title="play / pause (Space)">▶ play</button>
 <button id="next" title="next step (→)">▶|</button>
 <input id="step" type="range" min="0" value="0" aria-label="step">
 <span id="label">step 0</span>
 <label>speed <select id="speed" aria-label="speed">
  <option value="0.25">0.25×</option><option value="0.5">0.5×</option><option value="1" selected>1×</option>
  <option value="2">2×</option><option value="4">4×</option></select></label>
</div>
<div class="layout">
 <div class="images" id="columns"></div>
 <div class="side">
  <svg id="plot" viewBox="0 0 360 280"></svg>
  <ul class="legend" id="legend"></ul>
  <div class="keys">Keys: Space play / pause · ← / → step · Home / End first / last step</div>
 </div>
</div>
<script>
const columns = JSON.parse(document.getElementById("data").textContent);
const longest = Math.max(...columns.map(c => c.frames.length));
const slider = document.getElementById("step");
slider.max = longest - 1;
const container = document.getElementById("columns"), legend = document.getElementById("legend");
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
  const item = document.createElement("li"), swatch = document.createElement("span"),
        name = document.createElement("span");
  swatch.className = "swatch";
  swatch.style.borderTop = `3px ${k ? "dashed" : "solid"} ${column.colour}`;
  name.textContent = column.label;
  item.append(swatch, name); legend.appendChild(item);
});
const targetItem = document.createElement("li"), targetSwatch = document.createElement("span"),
      targetName = document.createElement("span");
targetSwatch.className = "swatch"; targetSwatch.style.borderTop = "2px dotted #888";
targetName.textContent = "target rC " + columns[0].target;
targetItem.append(targetSwatch, targetName); legend.appendChild(targetItem);
const NS = "http://www.w3.org/2000/svg", svg = document.getElementById("plot");
const W = 360, H = 280, L = 46, R = 12, T = 24, B = 40, last = Math.max(1, longest - 1);
const values = columns.flatMap(c => c.relatives).concat([columns[0].target]);
const pad = Math.max(0.01, 0.08 * (Math.max(...values) - Math.min(...values)));
const low = Math.floor((Math.min(...values) - pad) * 100) / 100;
const high = Math.ceil((Math.max(...values) + pad) * 100) / 100;
const px = i => L + i / last * (W - L - R), py = r => H - B - (r - low) / (high - low) * (H - T - B);
function add(tag, attrs, text) {
  const e = document.createElementNS(NS, tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (text !== undefined) e.textContent = text;
  svg.appendChild(e); return e;
}
add("text", {x: W / 2, y: 15, "font-size": 13, "text-anchor": "middle"}, "Relative coverage (rC) per step");
const tick = (high - low) / 5;
for (let k = 0; k <= 5; k++) {
  const y = low + k * tick;
  add("line", {x1: L, x2: W - R, y1: py(y), y2: py(y), stroke: "#ddd"});
  add("text", {x: L - 6, y: py(y) + 4, "font-size": 11, "text-anchor": "end"}, y.toFixed(2));
}
for (let i = 0; i <= last; i += Math.max(1, Math.ceil(last / 8))) {
  add("text", {x: px(i), y: H - B + 16, "font-size": 11, "text-anchor": "middle"}, String(i));
}
add("text", {x: (L + W - R) / 2, y: H - 6, "font-size": 12, "text-anchor": "middle"}, "step");
const middle = (T + H - B) / 2;
add("text", {x: 12, y: middle, "font-size": 12, transform: `rotate(-90 12 ${middle})`}, "rC");
const target = columns[0].target;
add("line", {x1: L, x2: W - R, y1: py(target), y2: py(target), stroke: "#888", "stroke-dasharray": "2 3"});
columns.forEach((column, k) => {
  add("polyline", {fill: "none", stroke: column.colour, "stroke-width": 2, "stroke-dasharray": k ? "6 4" : "",
    points: column.relatives.map((r, i) => `${px(i)},${py(r)}`).join(" ")});
});
const cursor = add("line", {x1: L, x2: L, y1: T, y2: H - B, stroke: "#000", "stroke-width": 1.5,
                             id: "cursor"});
function show(step) {
  step = Math.max(0, Math.min(longest - 1, step));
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
const play = document.getElementById("play"), speed = document.getElementById("speed");
function pause() { clearTimeout(timer); timer = null; play.textContent = "▶ play"; }
function advance() {
  const next = Number(slider.value) + 1;
  if (next > longest - 1) { pause(); return; }
  show(next);
  timer = setTimeout(advance, 800 / Number(speed.value));
}
function toggle() {
  if (timer) { pause(); return; }
  if (Number(slider.value) >= longest - 1) show(0);  // play again from the start
  play.textContent = "❚❚ pause";
  timer = setTimeout(advance, 800 / Number(speed.value));
}
const step = delta => { pause(); show(Number(slider.value) + delta); };
play.onclick = toggle;
slider.addEventListener("input", () => show(Number(slider.value)));
document.getElementById("previous").onclick = () => step(-1);
document.getElementById("next").onclick = () => step(1);
document.addEventListener("keydown", event => {
  if (event.target === speed || event.altKey || event.ctrlKey || event.metaKey) return;
  const keys = {" ": toggle, ArrowLeft: () => step(-1), ArrowRight: () => step(1),
                Home: () => step(-longest), End: () => step(longest)};
  if (!(event.key in keys)) return;
  event.preventDefault();  // no page scroll, no second step from a focused slider or button
  keys[event.key]();
});
show(0);
</script>
</body></html>
"""
