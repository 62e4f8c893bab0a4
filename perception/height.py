"""Wrinkle height from a metric depth image: how far the cloth's top surface stands above the flat cloth.

Coverage is blind to wrinkles inside the cloth's outline (a crumple of short interior pushes can
leave rC at 0.90–0.99), so the trial also measures height. Every cloth pixel with a valid depth is
back-projected through the pinhole camera into the robot base frame; its height above the flat
cloth's top surface (`flat_top_z`: the table plane plus the cloth's thickness) is the wrinkle
height there, clipped at 0 (cloth squeezed under its thickness or a table pixel on the mask's rim
is not a wrinkle). `height_rms_mm` is the RMS over the mask, `max_ridge_mm` the highest point
after a 5×5 median filter, so one speckle of sensor depth noise cannot set it.

Pure: arrays in, a dataclass out. The depth is z along the camera's optical axis in metres, pixel
for pixel aligned with the mask (MuJoCo's depth render of the same camera; a D435's depth aligned
to colour). Distortion is ignored: the rays of a rectified colour stream are straight to well
under a pixel, which moves a height by far less than the depth's own noise.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import cv2
import numpy as np

from .errors import PerceptionError

MEDIAN_PX = 5  # the ridge filter's window: wider than depth speckle, narrower than any wrinkle


@dataclass(frozen=True)
class HeightMeasure:
    height_rms_mm: float  # RMS height of the cloth's top surface above the flat cloth, over the mask
    max_ridge_mm: float  # highest point of the median-filtered height map over the mask
    valid_fraction: float  # share of mask pixels with a usable depth (a D435 leaves holes)

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def height_map(
    depth_m: np.ndarray, camera_matrix: np.ndarray, base_T_cam: np.ndarray, flat_top_z: float
) -> np.ndarray:
    """(H, W) height in metres of every pixel's surface point above the plane z = `flat_top_z`
    of the base frame (unclipped); NaN where the depth is missing (0, negative or not finite)."""
    depth = np.asarray(depth_m, np.float32)
    if depth.ndim != 2:
        raise PerceptionError(f"a depth image must be (H, W) metres, got shape {depth.shape}")
    K = np.asarray(camera_matrix, float)
    rotation_z, origin_z = np.asarray(base_T_cam, float)[2, :3], float(base_T_cam[2, 3])
    # base-frame z = r · (x/z, y/z, 1) · depth + t_z: the per-pixel factor is separable in u and v
    along_u = (rotation_z[0] * (np.arange(depth.shape[1]) - K[0, 2]) / K[0, 0]).astype(np.float32)
    along_v = (rotation_z[1] * (np.arange(depth.shape[0]) - K[1, 2]) / K[1, 1] + rotation_z[2]).astype(
        np.float32
    )
    with np.errstate(invalid="ignore"):
        heights = (along_v[:, None] + along_u[None, :]) * depth + np.float32(origin_z - flat_top_z)
        heights[~(depth > 0)] = np.nan  # missing depth (0) and NaN alike
    return heights


def measure_height(
    depth_m: np.ndarray,
    mask: np.ndarray,
    camera_matrix: np.ndarray,
    base_T_cam: np.ndarray,
    flat_top_z: float,
) -> HeightMeasure:
    """Wrinkle height of the cloth in `mask` (bool, same size as the depth image).

    `camera_matrix` is the 3×3 K of the image the depth is aligned to, `base_T_cam` the OpenCV
    camera frame in the base frame, `flat_top_z` the base-frame height of a flat cloth's top surface
    (`TableGeometry.cloth_top_z`). A mask without a single valid depth pixel measures 0 with
    `valid_fraction` 0, so the caller can tell "flat" from "not measured"."""
    mask = np.asarray(mask, bool)
    if mask.shape != np.shape(depth_m):
        raise PerceptionError(
            f"the cloth mask {mask.shape} and the depth image {np.shape(depth_m)} must be the same size: "
            "align the depth to the colour image first"
        )
    heights = height_map(depth_m, camera_matrix, base_T_cam, flat_top_z)
    valid = mask & np.isfinite(heights)
    count = int(np.count_nonzero(valid))
    if count == 0:
        return HeightMeasure(0.0, 0.0, 0.0)
    above = np.clip(heights[valid], 0.0, None)
    filled = np.where(valid, np.clip(np.nan_to_num(heights), 0.0, None), 0.0).astype(np.float32)
    ridge = cv2.medianBlur(filled, MEDIAN_PX)[valid]
    return HeightMeasure(
        height_rms_mm=float(np.sqrt(np.mean(above**2)) * 1e3),
        max_ridge_mm=float(ridge.max() * 1e3),
        valid_fraction=count / max(1, int(np.count_nonzero(mask))),
    )
