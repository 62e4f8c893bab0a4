"""Input normalisation: every perception entry point sees a contiguous uint8 BGR image."""

from __future__ import annotations

import cv2
import numpy as np

from .errors import PerceptionError


def as_bgr(image: np.ndarray) -> np.ndarray:
    """Return `image` as an (H, W, 3) uint8 BGR array.

    Grey images are expanded (they carry no saturation, so automatic segmentation will then
    report that it found no cloth); BGRA images lose their alpha channel. Anything else is
    refused with a message saying what was received.
    """
    if not isinstance(image, np.ndarray):
        raise PerceptionError(f"expected a numpy image array, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise PerceptionError(
            f"expected an 8-bit image (uint8), got dtype {image.dtype}; convert it first, "
            "e.g. cv2.convertScaleAbs or (img * 255).astype(np.uint8) for floats in [0, 1]"
        )
    if image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 1):
        return cv2.cvtColor(np.ascontiguousarray(image.reshape(image.shape[:2])), cv2.COLOR_GRAY2BGR)
    if image.ndim == 3 and image.shape[2] == 4:
        return cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_BGRA2BGR)
    if image.ndim == 3 and image.shape[2] == 3:
        return np.ascontiguousarray(image)
    raise PerceptionError(f"expected an H×W×3 BGR image, got an array of shape {image.shape}")
