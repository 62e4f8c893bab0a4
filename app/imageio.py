"""Reading and writing image files for the command line (perception itself does no I/O)."""

from __future__ import annotations

from perception.errors import MwordError
from pathlib import Path

import cv2
import numpy as np


class ImageFileError(MwordError, ValueError):
    """A path that does not hold an image we can read, or cannot be written."""


def read_image(path: str | Path) -> np.ndarray:
    """Read an image file as uint8 (grey, BGR or BGRA as stored); 16-bit images are scaled to 8."""
    path = Path(path)
    if not path.is_file():
        raise ImageFileError(f"{path}: no such file")
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise ImageFileError(f"{path}: not a readable image (use PNG, JPEG, BMP or TIFF)")
    if image.dtype == np.uint16:
        image = (image >> 8).astype(np.uint8)
    elif image.dtype != np.uint8:
        raise ImageFileError(f"{path}: unsupported pixel type {image.dtype}; save it as 8-bit")
    return image


def write_image(path: str | Path, image: np.ndarray) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), image):
        raise ImageFileError(f"{path}: could not write the image (check the extension, e.g. .png)")
    return path
