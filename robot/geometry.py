"""Pinhole camera geometry and the pixel → table chain (the seed's Eq. 1–2).

Frames: the camera frame is OpenCV's (x right, y down, z forward); poses are 4×4 homogeneous
matrices named a_T_b (b's frame expressed in a). For the eye-in-hand rig,
base_T_cam = base_T_tool · tool_T_cam; the simulated fixed camera gives base_T_cam directly.

The primary pixel → world path casts the undistorted ray through the pixel and intersects it
with the plane the cloth's top lies in (table height + cloth thickness); the ball finger's centre
then sits one radius above that point. Depth is only ever a check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from perception.errors import MwordError
from perception.strict import convert

MAX_IMAGE_SIDE = 16384
MAX_FOCAL_RATIO = 30  # fx ≤ 30 × the image's longest side: a field of view of at least ~2°


class GeometryError(MwordError, ValueError):
    """A pixel or pose for which the pixel → table chain has no answer."""


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics K plus OpenCV distortion (k1, k2, p1, p2[, k3 ...]); pixels (u, v)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, ...] = field(default_factory=tuple)

    @classmethod
    def from_fovy(cls, width: int, height: int, fovy_deg: float) -> CameraIntrinsics:
        """Square pixels, principal point at the image centre, vertical field of view fovy."""
        f = (height / 2) / np.tan(np.radians(fovy_deg) / 2)
        return cls(width, height, f, f, (width - 1) / 2, (height - 1) / 2)

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], float)

    @property
    def dist_coeffs(self) -> np.ndarray:
        return np.array(self.distortion, float) if self.distortion else np.zeros(5)

    def to_dict(self) -> dict[str, Any]:
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "distortion": list(self.distortion),
        }

    def __post_init__(self) -> None:
        """Plausible for a real camera, or refused: intrinsics come from files (calibration,
        session headers), and a 40000² image or a focal length of 1e6 px would size buffers or
        aim pushes after a typo."""
        if not (0 < self.width <= MAX_IMAGE_SIDE and 0 < self.height <= MAX_IMAGE_SIDE):
            raise GeometryError(
                f"camera intrinsics: image size {self.width}×{self.height} px is not between 1 and "
                f"{MAX_IMAGE_SIDE} px a side"
            )
        longest = max(self.width, self.height)
        if not (0 < self.fx <= MAX_FOCAL_RATIO * longest and 0 < self.fy <= MAX_FOCAL_RATIO * longest):
            raise GeometryError(
                f"camera intrinsics: focal length fx={self.fx} fy={self.fy} px is not between 0 and "
                f"{MAX_FOCAL_RATIO}× the image's {longest} px (a field of view under 2°)"
            )
        if not (0 <= self.cx <= self.width and 0 <= self.cy <= self.height):
            raise GeometryError(
                f"camera intrinsics: principal point ({self.cx}, {self.cy}) is outside the "
                f"{self.width}×{self.height} image"
            )
        if not all(math.isfinite(k) for k in self.distortion):
            raise GeometryError(f"camera intrinsics: distortion {list(self.distortion)} is not all finite")

    @classmethod
    def from_dict(cls, data: Any, source: str = "camera intrinsics") -> CameraIntrinsics:
        return convert(data, cls, source)


def make_pose(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = rotation
    pose[:3, 3] = np.ravel(translation)
    return pose


def invert_pose(pose: np.ndarray) -> np.ndarray:
    rotation, translation = pose[:3, :3], pose[:3, 3]
    return make_pose(rotation.T, -rotation.T @ translation)


def look_down_pose(position: tuple[float, float, float]) -> np.ndarray:
    """base_T_cam of a camera at `position` looking straight down, image right = +x, image down = −y."""
    return make_pose(np.diag([1.0, -1.0, -1.0]), np.asarray(position, float))


def pixel_rays(intrinsics: CameraIntrinsics, pixels: np.ndarray) -> np.ndarray:
    """Unit rays in the camera frame through (N, 2) pixels, distortion removed."""
    pixels = np.asarray(pixels, float).reshape(-1, 1, 2)
    normalised = cv2.undistortPoints(pixels, intrinsics.K, intrinsics.dist_coeffs).reshape(-1, 2)
    rays = np.column_stack([normalised, np.ones(len(normalised))])
    return rays / np.linalg.norm(rays, axis=1, keepdims=True)


def pixels_to_plane(
    intrinsics: CameraIntrinsics, base_T_cam: np.ndarray, pixels: np.ndarray, plane_z: float
) -> np.ndarray:
    """(N, 3) base-frame points where the pixels' rays meet the horizontal plane z = plane_z."""
    rays = pixel_rays(intrinsics, pixels) @ base_T_cam[:3, :3].T
    origin = base_T_cam[:3, 3]
    vertical = rays[:, 2]
    if np.any(np.abs(vertical) < 1e-9):
        raise GeometryError("a pixel's ray is parallel to the table plane: the camera must look at the table")
    distance = (plane_z - origin[2]) / vertical
    if np.any(distance <= 0):
        raise GeometryError(
            "the table plane is behind the camera for some pixel: check base_T_cam and plane height"
        )
    return origin + rays * distance[:, None]


def project_points(intrinsics: CameraIntrinsics, base_T_cam: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N, 2) pixels of (N, 3) base-frame points, with distortion: the inverse, for drawing."""
    cam_T_base = invert_pose(base_T_cam)
    rvec, _ = cv2.Rodrigues(cam_T_base[:3, :3])
    pixels, _ = cv2.projectPoints(
        np.asarray(points, float).reshape(-1, 1, 3),
        rvec,
        cam_T_base[:3, 3],
        intrinsics.K,
        intrinsics.dist_coeffs,
    )
    return pixels.reshape(-1, 2)


@dataclass(frozen=True)
class TableGeometry:
    """Heights that turn a table point into a finger target (metres, base frame)."""

    table_z: float = 0.0
    cloth_thickness: float = 0.003
    finger_radius: float = 0.02

    @property
    def cloth_top_z(self) -> float:
        return self.table_z + self.cloth_thickness

    @property
    def finger_center_z(self) -> float:
        """Height of the ball's centre when it rests on the cloth."""
        return self.cloth_top_z + self.finger_radius


def quaternion_xyzw(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) — panda-py's scalar-last order — of a rotation matrix."""
    m = np.asarray(rotation, float)
    trace = np.trace(m)
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = np.array([(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s])
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = np.array([0.0, 0.0, 0.0, (m[k, j] - m[j, k]) / s])
        q[i], q[j], q[k] = 0.25 * s, (m[j, i] + m[i, j]) / s, (m[k, i] + m[i, k]) / s
    return q / np.linalg.norm(q)
