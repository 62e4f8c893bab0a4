"""What is drawn on the live image for one page: the toggled mWORD layers of the last analysis,
the human's clicks and plan, and the policy's proposal.

While the robot moves (or a task builds) the last analysis describes a cloth that no longer
exists, so only the raw frame is shown until the new observation arrives. mWORD's layers are
drawn once per (observation, layers) and only their pixels are copied onto each new frame.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from perception import OverlayLayers, draw_overlay
from perception.overlay import BLACK, HUMAN_ORANGE, WHITE, draw_action, draw_label, draw_reach, draw_refused

from ..actions import PixelAction
from ..reach import PlanCheck, ReachMap

FIRST_CLICK_RADIUS = 16


@dataclass(frozen=True)
class Marks:
    """The marks on the image; `observation` is None while the picture is being changed."""

    observation: Any
    actor: str
    pending: tuple[float, float] | None
    second: tuple[float, float] | None  # where the direction click landed
    planned: PixelAction | None
    proposal: PixelAction | None
    plan_check: PlanCheck | None = None  # what the guard makes of `planned`
    reach: ReachMap | None = None  # where the finger may press


def draw_first_click(image: np.ndarray, point: tuple[float, float]) -> None:
    """A ring with a centre dot and a crosshair gap: visible on any cloth colour."""
    centre = (int(round(point[0])), int(round(point[1])))
    cv2.circle(image, centre, FIRST_CLICK_RADIUS + 2, BLACK, 5, cv2.LINE_AA)
    cv2.circle(image, centre, FIRST_CLICK_RADIUS, HUMAN_ORANGE, 3, cv2.LINE_AA)
    cv2.circle(image, centre, 3, WHITE, -1, cv2.LINE_AA)


def draw_second_click(image: np.ndarray, point: tuple[float, float]) -> None:
    centre = (int(round(point[0])), int(round(point[1])))
    cv2.drawMarker(image, centre, BLACK, cv2.MARKER_TILTED_CROSS, 20, 5, cv2.LINE_AA)
    cv2.drawMarker(image, centre, HUMAN_ORANGE, cv2.MARKER_TILTED_CROSS, 18, 2, cv2.LINE_AA)


def draw_plan(image: np.ndarray, plan: PixelAction, check: PlanCheck | None) -> None:
    """The human's plan as the robot would take it: refused in red with why, shortened to where
    the push really ends, else as clicked."""
    if check is not None and not check.allowed:
        draw_refused(image, plan.start, plan.end, check.label or "refused")
        return
    end = check.end if check is not None and check.end is not None else plan.end
    draw_action(image, plan.start, end, "human")
    if check is not None and check.shortened:
        draw_label(image, check.label or "", (end[0] + 10, end[1] + 24), HUMAN_ORANGE)


class Picture:
    def __init__(self) -> None:
        self._lock = threading.Lock()
        # The observation itself (held, so compared by identity it cannot be confused with a later
        # object at the same address), the layers, the drawn layer and its mask.
        self._cache: tuple[Any, OverlayLayers, np.ndarray, np.ndarray] | None = None

    def _mword_layer(self, observation: Any, layers: OverlayLayers) -> tuple[np.ndarray, np.ndarray]:
        with self._lock:
            if self._cache is None or self._cache[0] is not observation or self._cache[1] != layers:
                base = observation.frame.image
                drawn = draw_overlay(base, observation.result, layers)
                self._cache = (observation, layers, drawn, np.any(drawn != base, axis=2).astype(np.uint8))
            return self._cache[2], self._cache[3]

    def compose(self, image: np.ndarray, marks: Marks, flags: dict[str, bool]) -> np.ndarray:
        out = image.copy()
        observation = marks.observation
        analysed = observation is not None and observation.result is not None
        if analysed and any(flags[name] for name in ("heatmap", "arrows", "com", "center_block")):
            layers = OverlayLayers(
                heatmap=flags["heatmap"],
                arrows=flags["arrows"],
                com=flags["com"],
                center_block=flags["center_block"],
                action=False,
            )
            drawn, mask = self._mword_layer(observation, layers)
            cv2.copyTo(drawn, mask, out)
        if flags["action"] and analysed and marks.proposal is not None:
            draw_action(out, marks.proposal.start, marks.proposal.end, marks.actor)
        if flags.get("reach") and marks.reach is not None:
            draw_reach(out, marks.reach.outline, marks.reach.outside)
        if marks.planned is not None:
            draw_plan(out, marks.planned, marks.plan_check)
            if marks.second is not None:
                draw_second_click(out, marks.second)
        if marks.pending is not None:
            draw_first_click(out, marks.pending)
        return out
