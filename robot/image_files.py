"""Reading and writing image files: the one place the product turns a path into pixels and back.

cv2.imread/imwrite take the path as a C string and crash (segfault) on some non-UTF-8 file names,
so files are read as bytes (`np.fromfile`) and decoded with `cv2.imdecode`, and written encoded
(`cv2.imencode`) as bytes. A file's declared size is read from its header (Pillow opens lazily)
before anything is decoded, so a small PNG that declares 30000² pixels is refused instead of
allocating gigabytes.
"""

from __future__ import annotations

import io
from pathlib import Path

import cv2
import numpy as np
from PIL import Image, UnidentifiedImageError

from perception.errors import MwordError

MAX_PIXELS = 50_000_000  # a 20-megapixel camera frame fits twice over; 30000² does not
WRITABLE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


class ImageFileError(MwordError, ValueError):
    """A path that does not hold an image we can read, or cannot be written."""


def _too_large(where: str, declared: str) -> ImageFileError:
    return ImageFileError(
        f"{where}: declares {declared} pixels, more than the {MAX_PIXELS:,} this reads; "
        "downscale the image first"
    )


def declared_size(data: bytes, where: str) -> tuple[int, int]:
    """(width, height) from the header alone."""
    try:
        with Image.open(io.BytesIO(data)) as header:
            return header.size
    except Image.DecompressionBombError:  # Pillow's own limit, far above ours
        raise _too_large(where, "far more") from None
    except (UnidentifiedImageError, OSError, ValueError):
        raise ImageFileError(f"{where}: not a readable image (use PNG, JPEG, BMP or TIFF)") from None


def decode_image(data: bytes, where: str, flags: int = cv2.IMREAD_UNCHANGED) -> np.ndarray:
    width, height = declared_size(data, where)
    if width * height > MAX_PIXELS:
        raise _too_large(where, f"{width}×{height}")
    image = cv2.imdecode(np.frombuffer(data, np.uint8), flags)
    if image is None:
        raise ImageFileError(f"{where}: not a readable image (use PNG, JPEG, BMP or TIFF)")
    return image


def read_image(path: str | Path, flags: int = cv2.IMREAD_UNCHANGED) -> np.ndarray:
    """Read an image file as uint8 (grey, BGR or BGRA as stored); 16-bit images are scaled to 8."""
    path = Path(path)
    if path.is_dir():
        raise ImageFileError(f"{path} is a folder; give an image file")
    if not path.is_file():
        raise ImageFileError(f"{path}: no such file")
    image = decode_image(path.read_bytes(), str(path), flags)
    if image.dtype == np.uint16:
        image = (image >> 8).astype(np.uint8)
    elif image.dtype != np.uint8:
        raise ImageFileError(f"{path}: unsupported pixel type {image.dtype}; save it as 8-bit")
    return image


def encode_image(image: np.ndarray, suffix: str, where: str, quality: int | None = None) -> bytes:
    """The image as the bytes of a `suffix` file; `quality` is JPEG's (0–100), for frames and pages."""
    if suffix.lower() not in WRITABLE_SUFFIXES:
        raise ImageFileError(
            f"{where}: cannot write a {suffix or 'suffix-less'} image; end the name with "
            f"{', '.join(WRITABLE_SUFFIXES)}"
        )
    jpeg = suffix.lower() in (".jpg", ".jpeg")
    params = [cv2.IMWRITE_JPEG_QUALITY, quality] if jpeg and quality is not None else []
    ok, encoded = cv2.imencode(suffix, image, params)
    if not ok:
        raise ImageFileError(f"{where}: could not encode the image as {suffix}")
    return encoded.tobytes()


def write_image(path: str | Path, image: np.ndarray) -> Path:
    path = Path(path)
    data = encode_image(image, path.suffix, str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return path
