"""Driving the console in real headless Chromium (Debian's build, through Playwright): how this
machine starts it (as root, with no network beyond loopback), waiting for the page, and where an
image pixel lands on the page for a top-down view. The browser tests and `bench/console.py` share it.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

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


def wait_for(condition: Callable[[], object], timeout: float = 45.0, what: str = "condition") -> object:
    """Poll until `condition` is truthy. The default is generous: Chromium renders with software
    WebGL here, and on 2 cores shared with a simulation a first frame can take tens of seconds."""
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


def save_shot(page: Any, name: str) -> None:
    """A screenshot for people to look at, written only when MWORD_SHOTS names a folder (a test run
    otherwise writes nothing outside its temporary folders)."""
    folder = os.environ.get("MWORD_SHOTS")
    if folder:
        Path(folder).mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(Path(folder) / f"{name}.png"))
