"""Synthetic top-down cloth images with wrinkles at known places and angles.

Used by the tests, the perception bench and the shipped sample image: a saturated cloth on a
low-saturation table, lit uniformly, with sinusoidal ridges (a shading ripple) inside soft
circular patches. A ridge patch's normal is the direction mWORD must report (up to sign).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class RidgePatch:
    """Ridges whose normal is at `angle_deg` (0 = along +u, 90 = along +v) around `center` (u, v)."""

    center: tuple[float, float]
    angle_deg: float
    radius: float = 50.0
    wavelength: float = 20.0
    amplitude: float = 0.35


@dataclass(frozen=True)
class SyntheticCloth:
    size: tuple[int, int] = (720, 720)
    cloth_box: tuple[int, int, int, int] = (120, 120, 600, 600)
    cloth_bgr: tuple[int, int, int] = (170, 90, 40)
    table_bgr: tuple[int, int, int] = (118, 120, 122)
    patches: tuple[RidgePatch, ...] = field(default_factory=tuple)
    noise: float = 2.0
    seed: int = 0


def render(spec: SyntheticCloth) -> np.ndarray:
    """BGR uint8 image of `spec`; deterministic for a given seed."""
    height, width = spec.size
    rng = np.random.default_rng(spec.seed)
    v, u = np.mgrid[0:height, 0:width].astype(np.float32)
    shade = np.ones((height, width), np.float32)
    for patch in spec.patches:
        theta = np.deg2rad(patch.angle_deg)
        along = (u - patch.center[0]) * np.cos(theta) + (v - patch.center[1]) * np.sin(theta)
        distance2 = (u - patch.center[0]) ** 2 + (v - patch.center[1]) ** 2
        window = np.exp(-distance2 / (2 * (patch.radius / 1.5) ** 2))
        shade += patch.amplitude * window * np.cos(2 * np.pi * along / patch.wavelength)
    image = np.empty((height, width, 3), np.float32)
    image[:] = spec.table_bgr
    x0, y0, x1, y1 = spec.cloth_box
    cloth = np.zeros((height, width), bool)
    cloth[y0:y1, x0:x1] = True
    image[cloth] = np.asarray(spec.cloth_bgr, np.float32) * shade[cloth][:, None]
    image += rng.normal(0, spec.noise, image.shape).astype(np.float32)
    return np.clip(image, 0, 255).astype(np.uint8)


def cloth_mask(spec: SyntheticCloth) -> np.ndarray:
    height, width = spec.size
    x0, y0, x1, y1 = spec.cloth_box
    mask = np.zeros((height, width), bool)
    mask[y0:y1, x0:x1] = True
    return mask
