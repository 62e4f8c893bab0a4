"""`mword calibrate`: capture chessboard views at several robot poses (or read a saved folder of
images + poses), solve eye-in-hand hand-eye calibration and write the calibration file the Franka
backend loads (intrinsics + tool_T_cam)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import cv2
import numpy as np

from robot.calibration import (
    CalibrationError,
    Chessboard,
    HandEyeResult,
    calibrate_from_views,
    load_views,
    save_calibration,
)
from robot.geometry import CameraIntrinsics, make_pose
from robot.image_files import write_image
from robot.protocols import Camera

VIEWS = (3, 50)  # hand-eye needs ≥ 3; more than 50 adds time, not accuracy
TILT_DEG = (1.0, 45.0)  # 15–30° works; beyond 45° the board leaves the view


def check_orbit(count: int, tilt_deg: float) -> None:
    """Refuse a capture plan before the robot moves (or is even connected)."""
    if not VIEWS[0] <= count <= VIEWS[1]:
        raise CalibrationError(f"--views {count}: capture {VIEWS[0]} to {VIEWS[1]} views")
    if not TILT_DEG[0] <= tilt_deg <= TILT_DEG[1]:  # also refuses nan
        raise CalibrationError(
            f"--tilt {tilt_deg}: tilt {TILT_DEG[0]:g} to {TILT_DEG[1]:g} degrees between views"
        )


def orbit_poses(home: np.ndarray, count: int, tilt_deg: float, distance: float) -> list[np.ndarray]:
    """Flange poses tilted `tilt_deg` about axes all around, keeping the point `distance` along the
    tool's z axis (where the board lies) in the same place — so the board stays in view."""
    centre = home[:3, 3] + home[:3, 2] * distance
    poses = []
    for k in range(count):
        azimuth = 2 * np.pi * k / count
        angle = np.radians(tilt_deg) * (0.6 + 0.4 * ((k % 3) / 2))
        rotation = cv2.Rodrigues(np.array([np.cos(azimuth), np.sin(azimuth), 0.0]) * angle)[0]
        poses.append(make_pose(rotation @ home[:3, :3], centre + rotation @ (home[:3, 3] - centre)))
    return poses


def capture_views(
    robot,
    camera: Camera,
    folder: Path,
    count: int = 12,
    tilt_deg: float = 20.0,
    distance: float = 0.45,
    settle_s: float = 0.5,
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Move through the orbit, capture a frame at each pose, save images + poses.json as
    `load_views` reads them, and go back to the observation pose."""
    folder.mkdir(parents=True, exist_ok=True)
    home = robot.base_T_tool()
    images, poses, index = [], [], []
    for number, pose in enumerate(orbit_poses(home, count, tilt_deg, distance)):
        robot.move_to_flange(pose)
        time.sleep(settle_s)
        frame = camera.read()
        actual = robot.base_T_tool()
        name = f"view_{number:02d}.png"
        write_image(folder / name, frame.image)
        images.append(frame.image)
        poses.append(actual)
        index.append({"image": name, "base_T_tool": actual.tolist()})
    (folder / "poses.json").write_text(json.dumps(index, indent=1))
    (folder / "intrinsics.json").write_text(json.dumps(camera.intrinsics.to_dict()))
    robot.home()
    return images, poses


def report(result: HandEyeResult, intrinsics: CameraIntrinsics) -> str:
    lines = [
        f"views used: {result.views}   method: {result.method}",
        f"intrinsics: fx {intrinsics.fx:.1f} fy {intrinsics.fy:.1f} "
        f"cx {intrinsics.cx:.1f} cy {intrinsics.cy:.1f}",
        f"board consistency residual: {result.residual_mm:.2f} mm rms, {result.residual_deg:.2f}° max",
        f"largest rotation between poses: {result.rotation_spread_deg:.1f}°",
        "tool_T_cam:",
        np.array2string(result.tool_T_cam, precision=4, suppress_small=True),
    ]
    lines += [f"WARNING: {warning}" for warning in result.warnings]
    return "\n".join(lines)


def calibrate_folder(
    folder: Path, board: Chessboard, method: str, out: Path
) -> tuple[CameraIntrinsics, HandEyeResult]:
    images, poses = load_views(folder)
    intrinsics_file = folder / "intrinsics.json"
    intrinsics = None
    if intrinsics_file.is_file():
        try:
            intrinsics = CameraIntrinsics.from_dict(json.loads(intrinsics_file.read_text(encoding="utf-8")))
        except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as error:
            raise CalibrationError(
                f"{intrinsics_file}: not the camera intrinsics `mword calibrate` writes ({error})"
            ) from None
    intrinsics, result = calibrate_from_views(images, poses, board, intrinsics, method)
    save_calibration(out, intrinsics, result)
    return intrinsics, result


__all__ = ["CalibrationError", "calibrate_folder", "capture_views", "check_orbit", "orbit_poses", "report"]
