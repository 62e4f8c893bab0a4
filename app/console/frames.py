"""Sending the live picture to the pages: one JPEG encode per distinct picture for all pages, and
the image message queued from viser's event-loop thread.

Why the loop thread: viser's message buffer wakes its sender with `asyncio.Event.set()` called
directly in whichever thread queues a message (viser/infra/_async_message_buffer.py, `push`, viser
1.1). `Event.set` iterates the event's waiter deque, which the loop thread appends to and removes
from in `Event.wait` — so a frame queued from the console's frame thread while the loop began or
ended a wait raised "RuntimeError: deque mutated during iteration" (logged as "could not draw a
frame", the frame lost). Queued through `call_soon_threadsafe`, the set runs on the loop thread
and cannot overlap a wait.

Why encode here: `ImageHandle.image = rgb` encodes once per page (three pages: three encodes of
the same picture) after two colour conversions (our BGR → RGB, viser's RGB → BGR for OpenCV). The
picture is composed in BGR, encoded once, and the same bytes go to every page that shows it.
"""

from __future__ import annotations

import asyncio

import cv2
import numpy as np
import viser

JPEG_QUALITY = 80  # as the live image was added (view.ImageLayout.add_image)


def encode_jpeg(image_bgr: np.ndarray, quality: int = JPEG_QUALITY) -> bytes:
    ok, data = cv2.imencode(".jpg", image_bgr, [int(cv2.IMWRITE_JPEG_QUALITY), quality])
    if not ok:
        raise RuntimeError("OpenCV could not encode a live frame as JPEG")
    return data.tobytes()


def assign_jpeg(handle: viser.ImageHandle, data: bytes) -> None:
    """Set an image node's JPEG bytes — the props `ImageHandle.image` itself sets after encoding
    (viser/_scene_handles.py); the handle's `.image` array is then not kept, and nothing reads it."""
    handle._format = "jpeg"
    handle._data = data


class FrameSender:
    """Queues pre-encoded frames from any thread onto viser's event loop (`loop` is set once the
    server runs; no page exists before that)."""

    def __init__(self) -> None:
        self.loop: asyncio.AbstractEventLoop | None = None

    def send(self, handle: viser.ImageHandle, data: bytes) -> None:
        loop = self.loop
        if loop is None:
            raise RuntimeError("FrameSender.send before the server's event loop was attached")
        try:
            loop.call_soon_threadsafe(assign_jpeg, handle, data)
        except RuntimeError:
            pass  # the loop has closed: the server is stopping and no page will see this frame
