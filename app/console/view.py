"""The camera view shared by the console and the replay viewer: images laid flat in the scene,
seen straight from above, filling the canvas beside the docked panel; pan and zoom only.

viser's camera controls orbit on drag and rotate on the arrow keys, and have no switch for
that; so every camera update from a client that tilts or turns the view is answered by putting
the camera back straight above the images, keeping its pan and its height (the zoom).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import viser

FLIPPED = (0.0, 1.0, 0.0, 0.0)  # 180° about x: the image is upright seen from +z
GAP = 0.04  # between side-by-side images, in image widths
MARGIN = 1.03  # a little room around the images when fitted


@dataclass(frozen=True)
class ImageLayout:
    """`count` images of `width`×`height` pixels, each drawn 1 unit wide, in a row."""

    width: int
    height: int
    count: int = 1

    @property
    def render_w(self) -> float:
        return 1.0

    @property
    def render_h(self) -> float:
        return self.height / self.width

    def position(self, k: int) -> tuple[float, float, float]:
        return ((k - (self.count - 1) / 2) * (1.0 + GAP), 0.0, 0.0)

    @property
    def extent(self) -> tuple[float, float]:
        return self.count + GAP * (self.count - 1), self.render_h

    def add_image(
        self, scene: viser.SceneApi, k: int, image: np.ndarray, quality: int = 80
    ) -> viser.ImageHandle:
        return scene.add_image(
            f"/image_{k}",
            image,
            self.render_w,
            self.render_h,
            format="jpeg",
            jpeg_quality=quality,
            wxyz=FLIPPED,
            position=self.position(k),
            cast_shadow=False,
            receive_shadow=False,
        )

    def ray_to_pixel(
        self, k: int, origin: tuple[float, float, float], direction: tuple[float, float, float]
    ) -> tuple[float, float] | None:
        """Pixel of image k under a click ray (None: off it). Node (x, y) = world (x − x_k, −y);
        pixel (u, v) sits at node ((u/W − ½)·render_w, (v/H − ½)·render_h, 0)."""
        if abs(direction[2]) < 1e-9:
            return None
        t = -origin[2] / direction[2]
        if t <= 0:
            return None
        x = origin[0] + t * direction[0] - self.position(k)[0]
        y = -(origin[1] + t * direction[1])
        u, v = (x / self.render_w + 0.5) * self.width, (y / self.render_h + 0.5) * self.height
        return (u, v) if 0 <= u < self.width and 0 <= v < self.height else None


def fit_height(layout: ImageLayout, canvas_w: int, canvas_h: int, fov: float) -> float:
    """Camera height at which the whole row of images just fits the canvas."""
    extent_w, extent_h = layout.extent
    tan = math.tan(fov / 2)
    aspect = max(canvas_w, 1) / max(canvas_h, 1)
    return MARGIN * max(extent_h / 2 / tan, extent_w / 2 / (tan * aspect))


def look_down(client: viser.ClientHandle, x: float, y: float, height: float) -> None:
    with client.atomic():
        client.camera.up_direction = (0.0, 1.0, 0.0)
        client.camera.position = (x, y, height)
        client.camera.look_at = (x, y, 0.0)


def fit(client: viser.ClientHandle, layout: ImageLayout) -> None:
    """Reset view: the images fill the free canvas, centred."""
    camera = client.camera
    look_down(client, 0.0, 0.0, fit_height(layout, camera.image_width, camera.image_height, camera.fov))


def is_flat(camera: viser.CameraHandle, tolerance: float = 1e-3) -> bool:
    position, target = np.asarray(camera.position), np.asarray(camera.look_at)
    up = np.asarray(camera.up_direction)
    sideways = np.linalg.norm((target - position)[:2])
    return bool(
        sideways < tolerance * max(abs(position[2] - target[2]), 1e-6)
        and np.allclose(up, (0.0, 1.0, 0.0), atol=1e-3)
        and position[2] > target[2]
    )


def keep_flat(client: viser.ClientHandle, layout: ImageLayout) -> None:
    """Register the pan/zoom-only rule for this client (see the module docstring); a new canvas
    size (the first update, a resized window) fits the view again."""
    canvas = {"size": (0, 0)}

    def on_update(camera: viser.CameraHandle) -> None:
        size = (camera.image_width, camera.image_height)
        if size != canvas["size"] and size[0] > 0:
            canvas["size"] = size
            fit(client, layout)
        elif not is_flat(camera):
            target = np.asarray(camera.look_at)
            height = float(np.linalg.norm(np.asarray(camera.position) - target))
            look_down(client, float(target[0]), float(target[1]), height)

    client.camera.on_update(on_update)
