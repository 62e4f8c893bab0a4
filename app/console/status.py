"""The status strip and the control banner: what every operator needs at a glance, as text.

Pure functions of a `StatusFacts` snapshot, so the wording is tested without a browser.
"""

from __future__ import annotations

import html
from dataclasses import dataclass

from ..records import Stop, StopCode

HINTS = {
    "start": "Press **Start trial** to reset the cloth and record step 0.",
    "first": "**1.** Click the operation point on the cloth.",
    "second": "**2.** Click the direction to push (the length is the stretch distance). Esc cancels.",
    "ready": "**3.** Press **Execute** (Enter) to push — or click again to re-plan. Esc cancels. "
    "**Done** ends the trial when the cloth is as flat as you can get it.",
    "refused": "**The red plan cannot run:** {refusal}. Click a new operation point to plan "
    "again; Esc cancels.",
    "policy": "Press **Execute** (Enter) for {actor}'s proposal (red arrow), or turn on **Auto-run**.",
    "busy": "Wait: {busy}.",
    "stopped": "The trial has stopped. **Start trial** begins a new one.",
    "pair_next": "This arm is done. Press **Start pair / next arm** (in *Side by side*) to start "
    "{pair_next} on the same initial state.",
    "pair_done": "The pair is finished: both arms are in the *Side by side* table and the plot. "
    "**Start trial** or **Start pair / next arm** begins anew.",
    "estop": "E-STOP engaged. **Release e-stop** when it is safe.",
    "observing": "Observing: the page with control acts; you see its clicks and the robot live.",
}


@dataclass(frozen=True)
class StatusFacts:
    viewer: int  # the client this text is for
    controller: int | None
    robot: str
    moving_s: float | None  # seconds since the current push began
    busy: str | None  # what the console is doing (building a task, pushing, ...)
    actor: str
    step: int | None
    max_steps: int
    relative: float | None
    target: float
    stop: Stop | None
    estop: bool
    stage: str  # key of HINTS
    message: str | None  # for this client only
    controller_name: str | None = None  # "participant B" where the controller gave one
    study: str | None = None  # "trial 3 of 8 · participant B · easy seed 0 · arm human"
    blind: bool = False  # a blind human arm: mWORD's layers are off on every page
    pair_next: str | None = None  # "arm 2, mword": the pair's arm still to start
    refusal: str | None = None  # why the robot would refuse the human's plan, in image terms


BANNER = (
    '<div style="padding:8px 10px;border-radius:6px;font-weight:700;font-size:1.1em;'
    'background:{background};color:{colour}">{text}</div>'
)


def banner(facts: StatusFacts) -> str:
    """HTML: whose the console is, on every page; the e-stop above everything."""
    if facts.estop:
        text, background, colour = (
            "E-STOP ENGAGED — the robot will not move until released",
            "#c92a2a",
            "#fff",
        )
    elif facts.controller == facts.viewer:
        text, background, colour = "You have control", "#2b8a3e", "#fff"
    elif facts.controller is None:
        text, background, colour = "Observing — nobody has control (press Take control)", "#e9ecef", "#212529"
    else:
        who = facts.controller_name or f"client {facts.controller}"
        text, background, colour = f"Observing — {who} has control", "#e9ecef", "#212529"
    return BANNER.format(text=text, background=background, colour=colour)


STOP_WORDS = {
    StopCode.FLAT: "flat",
    StopCode.STEP_LIMIT: "step limit",
    StopCode.REFUSED: "refused",
    StopCode.ESTOP: "e-stop",
    StopCode.FAULT: "fault",
    StopCode.OPERATOR: "ended by the operator",
    StopCode.NEW_TRIAL: "a new trial was started",
    StopCode.CLOSED: "closed",
}


def stop_line(stop: Stop) -> str:
    """How the trial stopped in one short line: the code's words, the detail while it is short."""
    words = STOP_WORDS[stop.code]
    return f"{words}: {stop.detail}" if stop.detail and len(stop.detail) <= 60 else words


def strip(facts: StatusFacts) -> str:
    robot = facts.robot
    if facts.moving_s is not None:
        robot = f"moving {facts.moving_s:.1f} s"
    elif facts.busy:
        robot = f"{robot} · {facts.busy}"
    you = facts.controller_name if facts.controller_name and facts.viewer == facts.controller else None
    you = html.escape(you or f"client {facts.viewer}")
    lines = [f"**You are {you}** · **Robot:** {robot} · **Actor:** {facts.actor}"]
    if facts.study:
        lines.insert(0, f"**{html.escape(facts.study)}**")
    if facts.blind:
        lines.append("_Blind arm: the camera image and your own clicks only._")
    if facts.step is not None:
        progress = f"**Step {facts.step} of {facts.max_steps}**"
        if facts.relative is not None:
            progress += f" · rC {facts.relative:.3f} → target {facts.target:.3f}"
        lines.append(progress)
    else:
        lines.append("**No trial running**")
    if facts.stop is not None:
        lines.append(f"**Stopped:** {html.escape(stop_line(facts.stop))}")
    lines.append(hint(facts))
    return "  \n".join(lines)


def hint(facts: StatusFacts) -> str:
    stage = (
        "estop"
        if facts.estop
        else "busy"
        if facts.busy
        else "observing"
        if facts.controller != facts.viewer
        else facts.stage
    )
    text = HINTS[stage].format(
        actor=facts.actor, busy=facts.busy or "", refusal=facts.refusal or "", pair_next=facts.pair_next or ""
    )
    return "_" + text + "_"
