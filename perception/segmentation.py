"""Cloth segmentation by HSV thresholding (the seed's Algorithm 1, first step) and coverage.

Two ways to get a mask: explicit HSV bounds, as the thesis tuned them for its lab, or an
automatic default for the common lab set-up of a saturated cloth on a low-saturation table
(Otsu on the saturation channel). Both are cleaned the same way: the largest connected
component with its holes filled, because the cloth is one sheet and coverage must not count
specks of table glare or specular holes on the cloth.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .errors import PerceptionError


@dataclass(frozen=True)
class HsvBounds:
    """Inclusive OpenCV HSV bounds (H in 0..179, S and V in 0..255).

    A hue range with `lo[0] > hi[0]` wraps around 180, which is how a red cloth is described.
    """

    lo: tuple[int, int, int]
    hi: tuple[int, int, int]

    def __post_init__(self) -> None:
        for name, bound in (("lo", self.lo), ("hi", self.hi)):
            if len(bound) != 3:
                raise PerceptionError(f"HSV bound {name} needs three values H,S,V, got {bound!r}")
            h, s, v = bound
            if not (0 <= h <= 179 and 0 <= s <= 255 and 0 <= v <= 255):
                raise PerceptionError(
                    f"HSV bound {name}={bound!r} is out of range: H must be 0..179, S and V 0..255"
                )
        if self.lo[1] > self.hi[1] or self.lo[2] > self.hi[2]:
            raise PerceptionError(f"HSV bounds lo={self.lo} hi={self.hi}: S and V of lo must not exceed hi")


@dataclass(frozen=True)
class AutoSegmentation:
    """Otsu on saturation, with the limits that decide "no cloth" and "all cloth".

    `min_cloth_saturation` is the mean saturation a class must reach to be called cloth: when the
    more saturated Otsu class is below it there is no cloth in view; when even the less saturated
    class reaches it the whole image is cloth (a close-up).
    """

    min_cloth_saturation: int = 50
    blur_ksize: int = 5


def _largest_component_filled(mask: np.ndarray) -> np.ndarray:
    """The largest outer contour, filled: the largest component with its holes closed.

    Contours are ~30× faster than connected-component labelling on a 720² frame.
    """
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    filled = np.zeros(mask.shape, np.uint8)
    if contours:
        largest = max(contours, key=cv2.contourArea)
        cv2.drawContours(filled, [largest], -1, 1, thickness=cv2.FILLED)
    return filled.astype(bool)


def _threshold_hsv(hsv: np.ndarray, bounds: HsvBounds) -> np.ndarray:
    lo, hi = np.array(bounds.lo, np.uint8), np.array(bounds.hi, np.uint8)
    if bounds.lo[0] <= bounds.hi[0]:
        return cv2.inRange(hsv, lo, hi) > 0
    upper = cv2.inRange(hsv, lo, np.array([179, hi[1], hi[2]], np.uint8))
    lower = cv2.inRange(hsv, np.array([0, lo[1], lo[2]], np.uint8), hi)
    return (np.asarray(upper) > 0) | (np.asarray(lower) > 0)


def _threshold_auto(hsv: np.ndarray, auto: AutoSegmentation) -> np.ndarray:
    saturation = cv2.GaussianBlur(cv2.extractChannel(hsv, 1), (auto.blur_ksize, auto.blur_ksize), 0)
    threshold, binary = cv2.threshold(saturation, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    above = binary > 0
    # cv2.mean under a mask: the class means without numpy's boolean-index copies (0.8 → 0.1 ms)
    count = cv2.countNonZero(binary)
    high_mean = cv2.mean(saturation, binary)[0] if count else 0.0
    low_mean = cv2.mean(saturation, cv2.bitwise_not(binary))[0] if count < binary.size else high_mean
    if low_mean >= auto.min_cloth_saturation:
        return np.ones(saturation.shape, bool)
    if high_mean < auto.min_cloth_saturation:
        return np.zeros(saturation.shape, bool)
    return above


def segment_cloth(
    image_bgr: np.ndarray, bounds: HsvBounds | None = None, auto: AutoSegmentation = AutoSegmentation()
) -> np.ndarray:
    """Boolean cloth mask of a BGR image: HSV bounds if given, else the automatic default."""
    hsv = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2HSV)
    raw = _threshold_hsv(hsv, bounds) if bounds is not None else _threshold_auto(hsv, auto)
    if raw.all():
        return raw
    return _largest_component_filled(raw)


def coverage(mask: np.ndarray) -> float:
    """Cloth pixels / image pixels: the thesis's coverage metric."""
    return float(np.count_nonzero(mask)) / float(mask.size) if mask.size else 0.0


def parse_hsv(text: str) -> tuple[int, int, int]:
    """Parse "H,S,V" as given on the command line."""
    parts = text.split(",")
    try:
        values = tuple(int(p) for p in parts)
    except ValueError:
        raise PerceptionError(f"HSV value {text!r} must be three integers H,S,V, e.g. 0,80,40") from None
    if len(values) != 3:
        raise PerceptionError(f"HSV value {text!r} must be three integers H,S,V, e.g. 0,80,40")
    return values[0], values[1], values[2]
