"""One session step as the replay shows it: the stored frame with mWORD's analysis re-run on it
(with the session's own config), the action taken from it (recorded in the next step) in its
actor's colour, the actor's name on the image, and the step's facts in one line.

A frame that is missing, unreadable or outside the session folder becomes a placeholder with the
reason, so one bad file never makes a whole session unviewable. Sessions of every readable format
read the same: `load_session` gives them all as format 2 (app.records).
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

import cv2
import numpy as np

from perception import MwordConfig, OverlayLayers, PerceptionError, analyze, draw_overlay
from perception.errors import USER_ERRORS, ConfigError
from perception.overlay import BLACK, WHITE, actor_colour, draw_action
from robot.image_files import read_image

from ..records import StepRecord
from ..session import Session

LAYERS = OverlayLayers(action=False)
PLACEHOLDER_SIDE = 1280


@dataclass(frozen=True)
class ReplayStep:
    image: np.ndarray  # BGR, overlay drawn
    text: str  # the step's facts, one line


def session_config(session: Session) -> MwordConfig:
    try:
        return MwordConfig.from_dict(session.header.config.mword)
    except ConfigError:
        return MwordConfig()


def image_size(session: Session) -> tuple[int, int]:
    """The session camera's image size (720² for a session that recorded none); its intrinsics were
    range-checked when the session was read (app.session.read_header)."""
    camera = session.header.camera
    return (720, 720) if camera is None else (camera.intrinsics.width, camera.intrinsics.height)


def placeholder(size: tuple[int, int], reason: str) -> np.ndarray:
    """A grey image with the reason, in the frame's aspect but never more than PLACEHOLDER_SIDE
    pixels a side: a session of missing frames costs little memory whatever its camera."""
    scale = min(1.0, PLACEHOLDER_SIDE / max(size))
    width, height = max(1, round(size[0] * scale)), max(1, round(size[1] * scale))
    image = np.full((height, width, 3), 60, np.uint8)
    cv2.putText(
        image,
        "frame unavailable",
        (20, height // 2 - 10),
        cv2.FONT_HERSHEY_SIMPLEX,
        1.0,
        WHITE,
        2,
        cv2.LINE_AA,
    )
    cv2.putText(
        image, reason[:60], (20, height // 2 + 30), cv2.FONT_HERSHEY_SIMPLEX, 0.55, WHITE, 1, cv2.LINE_AA
    )
    return image


def load_frame(session: Session, step: StepRecord) -> tuple[np.ndarray | None, str]:
    """The step's frame (only from inside the session folder), else None and why."""
    path = session.frame_path(step)
    if path is None:
        if not step.frame:
            return None, step.frame_error or "no frame recorded"
        return None, f"frame {step.frame!r} is missing or outside the session folder"
    try:
        return read_image(path, cv2.IMREAD_COLOR), ""
    except USER_ERRORS as error:
        return None, str(error)


def label(image: np.ndarray, text: str, colour: tuple[int, int, int]) -> None:
    """The actor's name on the image, in its colour, on a dark band."""
    (width, _), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.85, 2)
    cv2.rectangle(image, (0, 0), (min(image.shape[1], width + 16), 38), BLACK, -1)
    cv2.putText(image, text, (8, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.85, colour, 2, cv2.LINE_AA)


def step_facts(session: Session, index: int) -> str:
    steps = session.steps
    step = steps[index]
    parts = [f"step {step.step} of {len(steps) - 1}", f"coverage {step.coverage:.4f}"]
    if step.relative_coverage is not None:
        parts.append(f"rC {step.relative_coverage:.3f}")
    if step.ended:
        try:
            parts.append(datetime.fromisoformat(step.ended).strftime("%H:%M:%S"))
        except ValueError:
            pass
    if step.action is not None and step.action.metres is not None and step.action.shortened:
        metres = step.action.metres
        parts.append(
            f"push shortened to {metres.distance * 100:.1f} of {metres.requested_distance * 100:.1f} cm"
        )
    if step.estopped:
        parts.append("E-STOPPED")
    message = step.robot.message if step.robot is not None else None
    if message and message != "pushed":
        parts.append(f"robot: {message}")
    if step.fault:
        parts.append(f"fault: {step.fault}")
    taken = steps[index + 1] if index + 1 < len(steps) else None
    if taken is not None and taken.pixels:
        start = taken.pixels[0]
        parts.append(f"next: {taken.policy} push from ({start[0]:.0f}, {start[1]:.0f})")
    elif taken is None:
        outcome = session.outcome
        parts.append(
            f"end: {outcome.stop}"
            if outcome is not None
            else "end: no outcome recorded (the session was cut off)"
        )
    return " · ".join(parts)


def actor_of(session: Session, index: int) -> str:
    """Who acts from this frame (the next step's actor); on the last frame, who made it; the
    session's first actor only when no step says (a trial may switch actor mid-way)."""
    steps = session.steps
    for step in (steps[index + 1] if index + 1 < len(steps) else None, steps[index]):
        if step is not None and step.policy != "observation":
            return step.policy
    return session.header.policy


def render_step(session: Session, index: int, config: MwordConfig) -> ReplayStep:
    step = session.steps[index]
    image, problem = load_frame(session, step)
    if image is None:
        return ReplayStep(
            placeholder(image_size(session), problem), step_facts(session, index) + f" · {problem}"
        )
    try:
        image = draw_overlay(image, analyze(image, config), LAYERS)
    except PerceptionError:
        pass  # no cloth in view: show the frame as it was
    taken = session.steps[index + 1].pixels if index + 1 < len(session.steps) else None
    actor = actor_of(session, index)
    if taken:
        draw_action(image, taken[0], taken[1], actor)
    label(image, actor, actor_colour(actor))
    return ReplayStep(image, step_facts(session, index))


def session_title(session: Session) -> str:
    header = session.header
    where = f"{header.task} seed {header.seed}" if header.task else header.backend
    pair = f" · pair {header.pair_id} arm {header.pair_arm}" if header.pair_id else ""
    return f"{header.policy} · {where} · {header.id}{pair}"


def relatives(session: Session) -> list[float]:
    """rC per step; a finished arm ends where it ended (no padding)."""
    return [float(s.relative_coverage or 0.0) for s in session.steps]
