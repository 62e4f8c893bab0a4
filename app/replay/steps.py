"""One session step as the replay shows it: the stored frame cropped to the cloth, mWORD's decision
as recorded when the step ran (`MwordSummary`: the centre block and the centre of mass — never
re-computed from the lossy JPEG, which would show a decision the trial did not make), the action
taken from it (recorded in the next step) in its actor's colour, the actor's name on the image,
and the step's facts in one line.

A frame that is missing, unreadable or outside the session folder becomes a placeholder with the
reason, so one bad file never makes a whole session unviewable. Sessions of every readable format
read the same: `load_session` gives them all as format 2 (app.records).
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

import cv2
import numpy as np

from perception import MwordConfig
from perception.errors import USER_ERRORS, ConfigError
from perception.overlay import BLACK, MAGENTA, WHITE, actor_colour, draw_action
from perception.segmentation import segment_cloth
from robot.image_files import read_image

from ..records import MwordSummary, StepRecord
from ..session import Session

PLACEHOLDER_SIDE = 1280
CROP_MARGIN = 0.04  # of the cloth's larger side, kept around it: room for a push that starts off it
Box = tuple[int, int, int, int]  # x0, y0, x1, y1 (exclusive) in frame pixels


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


def cloth_box(session: Session, config: MwordConfig) -> Box | None:
    """Where the cloth lies in the session's first and last frames (their union); None when
    neither frame shows cloth. Only the segmentation runs (for the crop), never mWORD's analysis."""
    found: list[Box] = []
    for step in (session.steps[0], session.steps[-1]):
        image, _ = load_frame(session, step)
        if image is None:
            continue
        mask = segment_cloth(image, config.hsv, config.auto_segmentation)
        if mask.all() or not mask.any():
            continue
        ys, xs = np.nonzero(mask)
        found.append((int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1))
    return union(found)


def union(boxes: list[Box]) -> Box | None:
    if not boxes:
        return None
    return (
        min(b[0] for b in boxes),
        min(b[1] for b in boxes),
        max(b[2] for b in boxes),
        max(b[3] for b in boxes),
    )


def crop_box(sessions: list[Session], configs: list[MwordConfig]) -> Box | None:
    """One square crop for sessions shown side by side (the same camera): around the union of
    their cloth, `CROP_MARGIN` beyond it, inside the frame; so each image is the same size and the
    same place on the table. None (the whole frame) when no frame shows cloth."""
    cloth = union([b for s, c in zip(sessions, configs, strict=True) if (b := cloth_box(s, c)) is not None])
    if cloth is None:
        return None
    x0, y0, x1, y1 = cloth
    width, height = image_size(sessions[0])
    side = min(round(max(x1 - x0, y1 - y0) * (1 + 2 * CROP_MARGIN)), width, height)
    left = min(max(0, (x0 + x1 - side) // 2), width - side)
    top = min(max(0, (y0 + y1 - side) // 2), height - side)
    return left, top, left + side, top + side


def draw_summary(image: np.ndarray, summary: MwordSummary, grid: tuple[int, int]) -> None:
    """mWORD's recorded decision: its centre block (a white box) and the cloth's centre of mass (a
    magenta cross), in the overlay's colours (perception.overlay)."""
    scale = max(1, round(min(image.shape[:2]) / 360))
    block_h, block_w = image.shape[0] / grid[0], image.shape[1] / grid[1]
    r, c = summary.center_block
    top_left = (int(c * block_w), int(r * block_h))
    bottom_right = (int((c + 1) * block_w), int((r + 1) * block_h))
    cv2.rectangle(image, top_left, bottom_right, BLACK, 4 * scale)
    cv2.rectangle(image, top_left, bottom_right, WHITE, 2 * scale)
    com = (round(summary.com[0]), round(summary.com[1]))
    cv2.drawMarker(image, com, BLACK, cv2.MARKER_CROSS, 16 * scale, 4 * scale, cv2.LINE_AA)
    cv2.drawMarker(image, com, MAGENTA, cv2.MARKER_CROSS, 14 * scale, 2 * scale, cv2.LINE_AA)


def crop(image: np.ndarray, box: Box | None) -> np.ndarray:
    """The box's part of a frame of the session's size (a placeholder is left whole)."""
    if box is None:
        return image
    x0, y0, x1, y1 = box
    if image.shape[1] < x1 or image.shape[0] < y1:
        return image
    return np.ascontiguousarray(image[y0:y1, x0:x1])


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
    if step.mword is not None:
        r, c = step.mword.center_block
        parts.append(
            f"mWORD: centre block ({r}, {c}), peak magnitude {step.mword.max_magnitude:.2f}, "
            f"{step.mword.operation_rule}"
        )
    elif step.problem:
        parts.append(f"no analysis: {step.problem}")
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


def render_step(session: Session, index: int, config: MwordConfig, box: Box | None = None) -> ReplayStep:
    """The step's frame with what was recorded drawn on it, then cut to `box` (`crop_box`)."""
    step = session.steps[index]
    image, problem = load_frame(session, step)
    if image is None:
        width, height = image_size(session) if box is None else (box[2] - box[0], box[3] - box[1])
        return ReplayStep(placeholder((width, height), problem), step_facts(session, index) + f" · {problem}")
    if step.mword is not None:
        draw_summary(image, step.mword, config.grid)
    taken = session.steps[index + 1].pixels if index + 1 < len(session.steps) else None
    actor = actor_of(session, index)
    if taken:
        draw_action(image, taken[0], taken[1], actor)
    image = crop(image, box)
    label(image, actor, actor_colour(actor))
    return ReplayStep(image, step_facts(session, index))


def _who_on_what(session: Session) -> str:
    header = session.header
    where = f"{header.task} seed {header.seed}" if header.task else header.backend
    return f"{header.policy} · {where}" + (f" · arm {header.pair_arm}" if header.pair_id else "")


def series_label(session: Session, sessions: list[Session]) -> str:
    """A plot legend's name for the session: who, on what (and which arm), whole — with the
    session id only when two sessions would otherwise read the same."""
    text = _who_on_what(session)
    twins = sum(_who_on_what(other) == text for other in sessions)
    return text if twins < 2 else f"{text} · {session.header.id}"


def session_title(session: Session) -> str:
    header = session.header
    where = f"{header.task} seed {header.seed}" if header.task else header.backend
    pair = f" · pair {header.pair_id} arm {header.pair_arm}" if header.pair_id else ""
    return f"{header.policy} · {where} · {header.id}{pair}"


def relatives(session: Session) -> list[float]:
    """rC per step; a finished arm ends where it ended (no padding)."""
    return [float(s.relative_coverage or 0.0) for s in session.steps]
