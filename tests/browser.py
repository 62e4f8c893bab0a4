"""Real headless Chromium (Debian's) driven by Playwright, plus helpers to click image pixels."""

from __future__ import annotations

import math
import time
from collections.abc import Callable

CHROMIUM = "/usr/bin/chromium"
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def wait_for(condition: Callable[[], object], timeout: float = 20.0, what: str = "condition") -> object:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


def pixel_to_page(page, client, pixel, layout, k: int = 0):
    """Page coordinates of image k's pixel (u, v) for a client looking straight down at the images."""
    canvas = page.locator("canvas").first.bounding_box()
    camera = client.camera
    x = layout.position(k)[0] + (pixel[0] / layout.width - 0.5) * layout.render_w
    y = -(pixel[1] / layout.height - 0.5) * layout.render_h  # node y = −world y
    distance = camera.position[2]
    half_h = distance * math.tan(camera.fov / 2)
    half_w = half_h * canvas["width"] / canvas["height"]
    screen_x = (x - camera.position[0]) / half_w
    screen_y = (y - camera.position[1]) / half_h
    return (
        canvas["x"] + (screen_x + 1) / 2 * canvas["width"],
        canvas["y"] + (1 - screen_y) / 2 * canvas["height"],
    )


CAMERA_MESSAGE = {
    "type": "ViewerCameraMessage",
    "wxyz": [0.0, 1.0, 0.0, 0.0],
    "position": [0.0, 0.0, 1.0],
    "fov": 1.3,
    "near": 0.01,
    "far": 100.0,
    "image_height": 800,
    "image_width": 800,
    "look_at": [0.0, 0.0, 0.0],
    "up_direction": [0.0, 1.0, 0.0],
}


class RawClient:
    """A websocket client speaking viser's protocol by hand (msgpack messages), as a hostile or
    scripted client would: it sends what no page of ours sends."""

    def __init__(self, port: int, origin: str | None = None, path: str = "/") -> None:
        import viser
        from websockets.sync.client import connect

        self.socket = connect(
            f"ws://127.0.0.1:{port}{path}",
            origin=origin or f"http://127.0.0.1:{port}",
            subprotocols=[f"viser-v{viser.__version__}"],
            max_queue=None,
            open_timeout=10,
        )
        self.send(CAMERA_MESSAGE)  # viser runs its connect callbacks on a client's first camera state

    def send(self, message: dict) -> None:
        import msgspec

        self.socket.send(msgspec.msgpack.encode(message))

    def press(self, handle) -> None:
        self.send({"type": "GuiUpdateMessage", "uuid": handle._impl.uuid, "updates": {"value": True}})

    def set_value(self, handle, value) -> None:
        self.send({"type": "GuiUpdateMessage", "uuid": handle._impl.uuid, "updates": {"value": value}})

    def close(self) -> None:
        self.socket.close()
