"""Drawing mWORD's result over a frame (heatmap, per-block arrows, CoM, blocks, action).

Pure: image and result in, new image out. The console toggles layers; `mword analyze --overlay`
draws them all. Colours follow the thesis's Fig. 2: blue = centre block, red = operation point.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .mword import MwordResult

BLUE, RED, WHITE, BLACK, YELLOW = (255, 80, 0), (0, 0, 255), (255, 255, 255), (0, 0, 0), (0, 220, 255)


@dataclass(frozen=True)
class OverlayLayers:
    heatmap: bool = True
    arrows: bool = True
    com: bool = True
    center_block: bool = True
    action: bool = True
    heatmap_alpha: float = 0.45


def heatmap_image(result: MwordResult) -> np.ndarray:
    """The per-block magnitude as a full-size JET colour image (blocks stay crisp)."""
    peak = float(result.magnitude.max())
    scaled = np.zeros_like(result.magnitude) if peak <= 0 else result.magnitude / peak
    blocks = cv2.applyColorMap((scaled * 255).astype(np.uint8), cv2.COLORMAP_JET)
    height, width = result.image_size
    return cv2.resize(blocks, (width, height), interpolation=cv2.INTER_NEAREST)


def _point(p: tuple[float, float]) -> tuple[int, int]:
    return int(round(p[0])), int(round(p[1]))


def draw_arrow(
    image: np.ndarray, start: tuple[float, float], end: tuple[float, float], colour, thickness: int
) -> None:
    cv2.arrowedLine(image, _point(start), _point(end), BLACK, thickness + 2, cv2.LINE_AA, tipLength=0.25)
    cv2.arrowedLine(image, _point(start), _point(end), colour, thickness, cv2.LINE_AA, tipLength=0.25)


def draw_overlay(
    image_bgr: np.ndarray, result: MwordResult, layers: OverlayLayers = OverlayLayers()
) -> np.ndarray:
    out = image_bgr.copy()
    scale = max(1, round(min(result.image_size) / 360))
    if layers.heatmap:
        heat = heatmap_image(result)
        blended = cv2.addWeighted(out, 1 - layers.heatmap_alpha, heat, layers.heatmap_alpha, 0)
        out[result.mask] = blended[result.mask]
    block_h, block_w = result.block_size
    if layers.arrows:
        peak = float(result.magnitude.max()) or 1.0
        half = 0.45 * min(block_h, block_w)
        rows, cols = result.grid
        for r in range(rows):
            for c in range(cols):
                m = float(result.magnitude[r, c])
                if m <= 0.05 * peak:
                    continue
                u, v = result.block_center(r, c)
                dx, dy = result.direction[r, c]
                length = half * (0.3 + 0.7 * m / peak)
                draw_arrow(out, (u, v), (u + dx * length, v + dy * length), WHITE, scale)
    if layers.center_block:
        r, c = result.center_block
        top_left = (int(c * block_w), int(r * block_h))
        bottom_right = (int((c + 1) * block_w), int((r + 1) * block_h))
        cv2.rectangle(out, top_left, bottom_right, BLUE, 2 * scale)
        cv2.circle(out, _point(result.block_center(r, c)), 4 * scale, BLUE, -1, cv2.LINE_AA)
    if layers.com:
        cv2.drawMarker(out, _point(result.com), YELLOW, cv2.MARKER_CROSS, 14 * scale, 2 * scale, cv2.LINE_AA)
    if layers.action and result.operation_point is not None and result.stretch_end is not None:
        draw_arrow(out, result.operation_point, result.stretch_end, RED, 2 * scale)
        cv2.circle(out, _point(result.operation_point), 5 * scale, RED, -1, cv2.LINE_AA)
    return out
