"""Drawing mWORD's result over a frame (heatmap, per-block arrows, CoM, centre block, action).

Pure: image and result in, new image out. The console toggles layers; `mword analyze --overlay`
draws them all; the replay and its HTML export use the same colours.

Colours (one meaning each, everywhere): mWORD's action red, the human's orange; per-block
arrows white; the centre block a white box; the centre of mass a magenta cross. The heatmap is
viridis (purple → green → yellow, colour ∝ √magnitude so the common low values are not all
purple) on a FIXED scale: the block magnitude (the Gabor orientation
contrast, max − min over θ; it has no unit) is shown from 0 (no tint) to `HEATMAP_FULL_SCALE`
(full colour), so a flat cloth (peaks ≈ 0.06 in the simulated world) looks untinted and a
crumpled one (peaks 3–7) lights up — the colours of two frames can be compared. A tint alone
vanishes on a cloth of the colormap's own hue (purple on blue changed pixels by ~9/255), so every
tinted block starts at `HEATMAP_MIN_ALPHA` and iso-lines at `HEATMAP_LEVELS`, each in its level's
colour over a black edge, outline the wrinkles on any cloth; an on-image scale bar names the
levels. Arrow length uses the same scale.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .mword import MwordResult

BGR = tuple[int, int, int]
MWORD_RED: BGR = (0, 0, 255)
HUMAN_ORANGE: BGR = (0, 140, 255)
WHITE: BGR = (255, 255, 255)
BLACK: BGR = (0, 0, 0)
MAGENTA: BGR = (255, 0, 255)
HEATMAP_FULL_SCALE = 6.0  # block magnitude shown at full colour (see the module docstring)
HEATMAP_MAX_ALPHA = 0.75
HEATMAP_MIN_ALPHA = 0.3  # a tinted block is never fainter than this
HEATMAP_FLOOR = 0.02  # scaled magnitudes below this are not tinted at all
HEATMAP_LEVELS = (0.75, 1.5, 3.0)  # magnitudes outlined by iso-lines (and ticked on the scale bar)
HEATMAP_UNIT = "wrinkle magnitude (Gabor contrast, no unit)"


def actor_colour(actor: str) -> BGR:
    """The human's actions orange; a policy's (mWORD, and the random baseline) red."""
    return HUMAN_ORANGE if actor == "human" else MWORD_RED


@dataclass(frozen=True)
class OverlayLayers:
    heatmap: bool = True
    arrows: bool = True
    com: bool = True
    center_block: bool = True
    action: bool = True


def scaled_magnitude(result: MwordResult) -> np.ndarray:
    """Per-block magnitude on the fixed scale, 0..1."""
    return np.clip(result.magnitude / HEATMAP_FULL_SCALE, 0.0, 1.0)


def heatmap_image(result: MwordResult) -> tuple[np.ndarray, np.ndarray]:
    """Full-size viridis colour and per-pixel opacity of the block magnitudes (blocks stay crisp)."""
    scaled = scaled_magnitude(result)
    blocks = cv2.applyColorMap((np.sqrt(scaled) * 255).astype(np.uint8), cv2.COLORMAP_VIRIDIS)
    height, width = result.image_size
    colour = cv2.resize(blocks, (width, height), interpolation=cv2.INTER_NEAREST)
    strength = HEATMAP_MIN_ALPHA + np.sqrt(scaled) * (HEATMAP_MAX_ALPHA - HEATMAP_MIN_ALPHA)
    opacity = np.where(scaled < HEATMAP_FLOOR, 0.0, strength)
    alpha = cv2.resize(opacity.astype(np.float32), (width, height), interpolation=cv2.INTER_NEAREST)
    return colour, alpha


def colour_bar(width: int = 240, height: int = 14) -> np.ndarray:
    """The heatmap's colours as a BGR strip, 0 on the left to HEATMAP_FULL_SCALE on the right; a
    magnitude m sits at √(m / full scale) of the width."""
    ramp = np.linspace(0, 255, width).astype(np.uint8)[None, :].repeat(height, axis=0)
    return cv2.applyColorMap(ramp, cv2.COLORMAP_VIRIDIS)


def level_colour(magnitude: float) -> BGR:
    """The heatmap's colour at a magnitude on the fixed scale."""
    value = np.uint8(np.sqrt(np.clip(magnitude / HEATMAP_FULL_SCALE, 0.0, 1.0)) * 255)
    b, g, r = cv2.applyColorMap(np.array([[value]], np.uint8), cv2.COLORMAP_VIRIDIS)[0, 0]
    return int(b), int(g), int(r)


def draw_heat_lines(image: np.ndarray, result: MwordResult, scale: int = 1) -> None:
    """Iso-lines of the block magnitude at `HEATMAP_LEVELS` (on the cloth only): each level's
    colour over a black edge, so the wrinkles' outline shows whatever the cloth's colour."""
    height, width = result.image_size
    smooth = cv2.resize(result.magnitude.astype(np.float32), (width, height), interpolation=cv2.INTER_LINEAR)
    smooth = np.where(result.mask, smooth, 0.0)
    for level in HEATMAP_LEVELS:
        inside = (smooth >= level).astype(np.uint8)
        contours, _ = cv2.findContours(inside, cv2.RETR_LIST, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(image, contours, -1, BLACK, 4 * scale, cv2.LINE_AA)
        cv2.drawContours(image, contours, -1, level_colour(level), 2 * scale, cv2.LINE_AA)


def draw_heat_legend(image: np.ndarray, scale: int = 1) -> None:
    """The heatmap's scale on the image itself (bottom left): the colour bar, ticks at 0, the
    iso-line levels and full scale, and what is measured."""
    font, size = cv2.FONT_HERSHEY_SIMPLEX, 0.3 * scale
    bar_w, bar_h, pad = 130 * scale, 8 * scale, 5 * scale
    x0, y1 = pad + 4, image.shape[0] - pad - 4
    y0 = y1 - bar_h - 26 * scale
    text_w = cv2.getTextSize(HEATMAP_UNIT, font, size, 1)[0][0]
    cv2.rectangle(
        image, (x0 - pad, y0 - pad), (x0 + max(bar_w + 10 * scale, text_w) + pad, y1 + 2), BLACK, -1
    )
    bar = colour_bar(bar_w, bar_h)
    top = y0 + 10 * scale
    image[top : top + bar_h, x0 : x0 + bar_w] = bar
    cv2.putText(image, HEATMAP_UNIT, (x0, y0 + 6 * scale), font, size, WHITE, 1, cv2.LINE_AA)
    labelled = -(10**6)
    for tick in (0.0, *HEATMAP_LEVELS, HEATMAP_FULL_SCALE):
        x = x0 + int(round(np.sqrt(tick / HEATMAP_FULL_SCALE) * (bar_w - 1)))  # the colour is ∝ √
        cv2.line(image, (x, top + bar_h), (x, top + bar_h + 3 * scale), WHITE, 1)
        if x - labelled >= 22 * scale:  # every tick marked; labelled where the text has room
            cv2.putText(image, f"{tick:g}", (x - 4 * scale, y1 - 2), font, size, WHITE, 1, cv2.LINE_AA)
            labelled = x


def _point(p: tuple[float, float] | np.ndarray) -> tuple[int, int]:
    return int(round(p[0])), int(round(p[1]))


def draw_arrow(
    image: np.ndarray, start: tuple[float, float], end: tuple[float, float], colour: BGR, thickness: int
) -> None:
    cv2.arrowedLine(image, _point(start), _point(end), BLACK, thickness + 2, cv2.LINE_AA, tipLength=0.25)
    cv2.arrowedLine(image, _point(start), _point(end), colour, thickness, cv2.LINE_AA, tipLength=0.25)


def draw_action(
    image: np.ndarray, start: tuple[float, float], end: tuple[float, float], actor: str, scale: int = 1
) -> None:
    """An action as drawn everywhere: a dot on the operation point and an arrow along the push."""
    colour = actor_colour(actor)
    draw_arrow(image, start, end, colour, 3 * scale)
    cv2.circle(image, _point(start), 8 * scale, BLACK, -1, cv2.LINE_AA)
    cv2.circle(image, _point(start), 6 * scale, colour, -1, cv2.LINE_AA)


def draw_overlay(
    image_bgr: np.ndarray, result: MwordResult, layers: OverlayLayers = OverlayLayers()
) -> np.ndarray:
    out = image_bgr.copy()
    scale = max(1, round(min(result.image_size) / 360))
    if layers.heatmap:
        colour, alpha = heatmap_image(result)
        alpha = np.where(result.mask, alpha, 0.0)[..., None]
        out = (out * (1.0 - alpha) + colour * alpha).astype(np.uint8)
        draw_heat_lines(out, result, scale)
    block_h, block_w = result.block_size
    if layers.arrows:
        scaled = scaled_magnitude(result)
        half = 0.45 * min(block_h, block_w)
        rows, cols = result.grid
        for r in range(rows):
            for c in range(cols):
                if scaled[r, c] <= 0.03:
                    continue
                u, v = result.block_center(r, c)
                dx, dy = result.direction[r, c]
                length = half * (0.3 + 0.7 * float(scaled[r, c]))
                draw_arrow(out, (u, v), (u + dx * length, v + dy * length), WHITE, scale)
    if layers.center_block:
        r, c = result.center_block
        top_left = (int(c * block_w), int(r * block_h))
        bottom_right = (int((c + 1) * block_w), int((r + 1) * block_h))
        cv2.rectangle(out, top_left, bottom_right, BLACK, 4 * scale)
        cv2.rectangle(out, top_left, bottom_right, WHITE, 2 * scale)
    if layers.com:
        cv2.drawMarker(out, _point(result.com), BLACK, cv2.MARKER_CROSS, 16 * scale, 4 * scale, cv2.LINE_AA)
        cv2.drawMarker(out, _point(result.com), MAGENTA, cv2.MARKER_CROSS, 14 * scale, 2 * scale, cv2.LINE_AA)
    if layers.action and result.operation_point is not None and result.stretch_end is not None:
        draw_action(out, result.operation_point, result.stretch_end, "mword", scale)
    if layers.heatmap:
        draw_heat_legend(out, scale)  # last: nothing covers the scale
    return out


LEGEND: tuple[tuple[str, BGR], ...] = (
    ("mWORD's action (proposal / push taken)", MWORD_RED),
    ("the human's action", HUMAN_ORANGE),
    ("white arrows: per-block stretch direction, length ∝ wrinkle magnitude", WHITE),
    ("white box: the most wrinkled (centre) block", WHITE),
    ("magenta cross: the cloth's centre of mass", MAGENTA),
)

REFUSED_RED: BGR = (40, 40, 230)  # a refused plan: dashed, crossed and labelled, never a solid arrow
REACH_LABEL = "arm's reach"
REACH_DIM = 0.6  # brightness kept outside the reach


def draw_label(image: np.ndarray, text: str, anchor: tuple[float, float], colour: BGR) -> None:
    """White text on a coloured box whose top-left is near `anchor`, kept inside the image."""
    font, scale, thickness = cv2.FONT_HERSHEY_SIMPLEX, 0.5, 1
    (w, h), base = cv2.getTextSize(text, font, scale, thickness)
    x = int(np.clip(anchor[0], 2, image.shape[1] - w - 8))
    y = int(np.clip(anchor[1], h + 8, image.shape[0] - base - 4))
    cv2.rectangle(image, (x - 4, y - h - 5), (x + w + 4, y + base + 3), BLACK, -1)
    cv2.rectangle(image, (x - 3, y - h - 4), (x + w + 3, y + base + 2), colour, -1)
    cv2.putText(image, text, (x, y), font, scale, WHITE, thickness, cv2.LINE_AA)


def _dashed(
    image: np.ndarray, a: np.ndarray, b: np.ndarray, colour: BGR, thickness: int, dash: float
) -> None:
    length = float(np.hypot(*(b - a)))
    for t0 in np.arange(0.0, max(length, 1e-9), 2 * dash):
        p = a + (b - a) * (t0 / max(length, 1e-9))
        q = a + (b - a) * (min(t0 + dash, length) / max(length, 1e-9))
        cv2.line(image, _point(p), _point(q), colour, thickness, cv2.LINE_AA)


def draw_refused(image: np.ndarray, start: tuple[float, float], end: tuple[float, float], label: str) -> None:
    """A plan the robot refuses: a dashed red line, a cross at its end and a short label, so it
    cannot be mistaken for a proposal or a push about to run."""
    a, b = np.asarray(start, float), np.asarray(end, float)
    _dashed(image, a, b, BLACK, 6, 8.0)
    _dashed(image, a, b, REFUSED_RED, 3, 8.0)
    cv2.circle(image, _point(start), 8, BLACK, -1, cv2.LINE_AA)
    cv2.circle(image, _point(start), 6, REFUSED_RED, -1, cv2.LINE_AA)
    cv2.drawMarker(image, _point(end), BLACK, cv2.MARKER_TILTED_CROSS, 24, 6, cv2.LINE_AA)
    cv2.drawMarker(image, _point(end), REFUSED_RED, cv2.MARKER_TILTED_CROSS, 22, 3, cv2.LINE_AA)
    draw_label(image, label, (end[0] + 10, end[1] + 24), REFUSED_RED)


def draw_reach(image: np.ndarray, outline: tuple[np.ndarray, ...], outside: np.ndarray | None = None) -> None:
    """Where the finger may press (the robot's workspace and reach on the image): what lies
    `outside` dimmed, the boundary dashed black and white (visible on any cloth), labelled once."""
    if outside is not None:
        image[outside] = (image[outside] * REACH_DIM).astype(np.uint8)
    for contour in outline:
        points = contour.reshape(-1, 2).astype(float)
        for a, b in zip(points, np.roll(points, -1, axis=0), strict=True):
            cv2.line(image, _point(a), _point(b), BLACK, 3, cv2.LINE_AA)
            _dashed(image, a, b, WHITE, 1, 6.0)
    if outline:
        largest = max(outline, key=cv2.contourArea).reshape(-1, 2)
        top = largest[np.argmin(largest[:, 1])]
        draw_label(image, REACH_LABEL, (top[0] + 6, top[1] + 20), (90, 90, 90))
