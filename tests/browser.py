"""Real headless Chromium (Debian's) driven by Playwright, plus helpers to click image pixels."""

from __future__ import annotations

import math
import time
from collections.abc import Callable

CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def wait_for(condition: Callable[[], object], timeout: float = 20.0, what: str = "condition") -> object:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


def pixel_to_page(page, client, pixel, width, height, render_w, render_h):
    """Page coordinates of image pixel (u, v) for a client looking straight down at the image."""
    canvas = page.locator("canvas").first.bounding_box()
    camera = client.camera
    x = (pixel[0] / width - 0.5) * render_w
    y = -(pixel[1] / height - 0.5) * render_h  # node y = −world y
    distance = camera.position[2]
    half_h = distance * math.tan(camera.fov / 2)
    half_w = half_h * canvas["width"] / canvas["height"]
    screen_x = (x - camera.position[0]) / half_w
    screen_y = (y - camera.position[1]) / half_h
    return (canvas["x"] + (screen_x + 1) / 2 * canvas["width"], canvas["y"] + (1 - screen_y) / 2 * canvas["height"])
