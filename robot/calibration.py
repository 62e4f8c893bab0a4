"""Eye-in-hand hand-eye calibration (the seed's AX = XB) with a chessboard.

From views of a fixed chessboard at several robot poses: detect the corners, solve each view's
cam_T_target by PnP, then `cv2.calibrateHandEye` for tool_T_cam. Two checks guard the result:
- conditioning: rotations between poses must be large (1° of spread gave 42 mm of error on
  these machines; 15–30° tilts are what work), else a warning;
- consistency: the board is fixed, so base_T_tool · tool_T_cam · cam_T_target must be the same
  for every view; its spread is the residual. A residual that vanishes when the robot poses are
  inverted means they were given as tool_T_base — the common mistake — and is an error.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from perception.errors import MwordError

from .geometry import CameraIntrinsics, invert_pose, make_pose

METHODS = {
    "tsai": cv2.CALIB_HAND_EYE_TSAI,
    "park": cv2.CALIB_HAND_EYE_PARK,
    "horaud": cv2.CALIB_HAND_EYE_HORAUD,
    "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
    "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
}
MIN_ROTATION_SPREAD_DEG = 10.0
MAX_CONSISTENT_MM = 10.0
RIGID_TOLERANCE = 1e-3  # a rotation read back from JSON is orthonormal far better than this
MAX_CAMERA_OFFSET_M = 0.5  # a hand-mounted camera sits within this of the flange
BOARD_CORNERS = (3, 60)  # OpenCV needs more than 2 inner corners a side
BOARD_SQUARE_M = (0.002, 0.5)


class CalibrationError(MwordError, ValueError):
    """Calibration input that cannot give a trustworthy tool_T_cam."""


@dataclass(frozen=True)
class Chessboard:
    columns: int = 9  # inner corners along a row
    rows: int = 6
    square: float = 0.025  # metres

    def object_points(self) -> np.ndarray:
        grid = np.mgrid[0 : self.columns, 0 : self.rows].T.reshape(-1, 2) * self.square
        return np.column_stack([grid, np.zeros(len(grid))]).astype(np.float32)

    def __post_init__(self) -> None:
        low, high = BOARD_CORNERS
        if not (low <= self.columns <= high and low <= self.rows <= high):
            raise CalibrationError(
                f"board {self.columns}x{self.rows}: give inner corners COLUMNSxROWS, each {low} to {high} "
                "(a 10×7-square board has 9x6)"
            )
        low_m, high_m = BOARD_SQUARE_M
        if not low_m <= self.square <= high_m:  # also refuses nan
            raise CalibrationError(
                f"square {self.square}: give the square size in metres, {low_m} to {high_m}"
            )

    @classmethod
    def parse(cls, text: str, square: float) -> Chessboard:
        try:
            columns, rows = (int(x) for x in text.lower().split("x"))
        except ValueError:
            raise CalibrationError(f"board {text!r}: give inner corners as COLUMNSxROWS, e.g. 9x6") from None
        return cls(columns, rows, square)


def detect_corners(image: np.ndarray, board: Chessboard) -> np.ndarray | None:
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    found, corners = cv2.findChessboardCorners(  # flags by keyword: the third positional is `corners`
        grey, (board.columns, board.rows), flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    )
    if not found:
        return None
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
    return cv2.cornerSubPix(grey, corners, (5, 5), (-1, -1), criteria)


def target_pose(corners: np.ndarray, board: Chessboard, intrinsics: CameraIntrinsics) -> np.ndarray:
    """cam_T_target of one view by PnP."""
    ok, rvec, tvec = cv2.solvePnP(board.object_points(), corners, intrinsics.K, intrinsics.dist_coeffs)
    if not ok:
        raise CalibrationError("solvePnP failed on a view")
    return make_pose(cv2.Rodrigues(rvec)[0], tvec)


def estimate_intrinsics(images: list[np.ndarray], board: Chessboard) -> tuple[CameraIntrinsics, float]:
    """Intrinsics from the same chessboard views (when the camera gives none). Returns (K, rms px)."""
    object_points, image_points = [], []
    for image in images:
        corners = detect_corners(image, board)
        if corners is not None:
            object_points.append(board.object_points())
            image_points.append(corners)
    if len(image_points) < 3:
        raise CalibrationError(
            f"only {len(image_points)} views show the {board.columns}x{board.rows} board; need ≥ 3"
        )
    height, width = images[0].shape[:2]
    rms, K, dist, _, _ = cv2.calibrateCamera(object_points, image_points, (width, height), None, None)
    return CameraIntrinsics(
        width, height, K[0, 0], K[1, 1], K[0, 2], K[1, 2], tuple(float(d) for d in dist.ravel())
    ), rms


def rotation_angle_deg(rotation: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(rotation) - 1) / 2, -1, 1))))


def rotation_spread_deg(poses: list[np.ndarray]) -> float:
    return max(
        rotation_angle_deg(a[:3, :3].T @ b[:3, :3]) for i, a in enumerate(poses) for b in poses[i + 1 :]
    )


def consistency(
    base_T_tools: list[np.ndarray], tool_T_cam: np.ndarray, cam_T_targets: list[np.ndarray]
) -> tuple[float, float]:
    """Spread of the (fixed) board's pose in the base frame: (rms mm, max deg)."""
    boards = [b @ tool_T_cam @ c for b, c in zip(base_T_tools, cam_T_targets, strict=True)]
    positions = np.array([board[:3, 3] for board in boards])
    rms_mm = float(np.sqrt(np.mean(np.sum((positions - positions.mean(0)) ** 2, axis=1))) * 1e3)
    max_deg = max(rotation_angle_deg(boards[0][:3, :3].T @ board[:3, :3]) for board in boards)
    return rms_mm, max_deg


def _solve(base_T_tools: list[np.ndarray], cam_T_targets: list[np.ndarray], method: int) -> np.ndarray:
    rotation, translation = cv2.calibrateHandEye(
        [p[:3, :3] for p in base_T_tools],
        [p[:3, 3] for p in base_T_tools],
        [p[:3, :3] for p in cam_T_targets],
        [p[:3, 3] for p in cam_T_targets],
        method=method,
    )
    return make_pose(rotation, translation)


@dataclass
class HandEyeResult:
    tool_T_cam: np.ndarray
    method: str
    views: int
    residual_mm: float
    residual_deg: float
    rotation_spread_deg: float
    warnings: list[str] = field(default_factory=list)


def solve_hand_eye(
    base_T_tools: list[np.ndarray], cam_T_targets: list[np.ndarray], method: str = "park"
) -> HandEyeResult:
    if method not in METHODS:
        raise CalibrationError(f"unknown hand-eye method {method!r}: choose one of {', '.join(METHODS)}")
    if len(base_T_tools) != len(cam_T_targets) or len(base_T_tools) < 3:
        raise CalibrationError(
            f"need ≥ 3 views with a robot pose each, got {len(base_T_tools)} poses and "
            f"{len(cam_T_targets)} board detections"
        )
    tool_T_cam = _solve(base_T_tools, cam_T_targets, METHODS[method])
    residual_mm, residual_deg = consistency(base_T_tools, tool_T_cam, cam_T_targets)
    if residual_mm > MAX_CONSISTENT_MM:
        inverted = [invert_pose(p) for p in base_T_tools]
        alternative = _solve(inverted, cam_T_targets, METHODS[method])
        alt_mm, _ = consistency(inverted, alternative, cam_T_targets)
        if alt_mm < residual_mm / 5:
            raise CalibrationError(
                f"the robot poses look inverted: the board moves {residual_mm:.0f} mm between views as "
                f"given, {alt_mm:.1f} mm with the poses inverted; give base_T_tool (the flange in the base "
                "frame), not tool_T_base"
            )
    camera_mount(tool_T_cam, "the solved tool_T_cam")
    spread = rotation_spread_deg(base_T_tools)
    warnings = []
    if spread < MIN_ROTATION_SPREAD_DEG:
        warnings.append(
            f"pose rotations are small (largest {spread:.1f}° between views): the solution is poorly "
            "conditioned — tilt the tool 15–30° about different axes between views"
        )
    if residual_mm > MAX_CONSISTENT_MM:
        warnings.append(
            f"views disagree on where the board is by {residual_mm:.1f} mm rms: check the board "
            "did not move and the poses were read when the robot was still"
        )
    return HandEyeResult(tool_T_cam, method, len(base_T_tools), residual_mm, residual_deg, spread, warnings)


def save_calibration(path: str | Path, intrinsics: CameraIntrinsics, result: HandEyeResult) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(
        json.dumps(
            {
                "intrinsics": intrinsics.to_dict(),
                "tool_T_cam": result.tool_T_cam.tolist(),
                "method": result.method,
                "views": result.views,
                "residual_mm": result.residual_mm,
                "residual_deg": result.residual_deg,
                "rotation_spread_deg": result.rotation_spread_deg,
                "warnings": result.warnings,
            },
            indent=2,
        )
    )
    return path


def rigid_pose(value: object, what: str) -> np.ndarray:
    """`value` as a 4×4 rigid transform (orthonormal right-handed rotation, last row 0 0 0 1), or
    CalibrationError saying what is wrong: a scaled or sheared matrix would bend every pixel ray."""
    try:
        pose = np.array(value, float)
    except (TypeError, ValueError):
        raise CalibrationError(f"{what} is not a 4×4 matrix of numbers") from None
    if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
        raise CalibrationError(f"{what} is not a finite 4×4 matrix (shape {pose.shape})")
    rotation = pose[:3, :3]
    orthogonality = float(np.abs(rotation.T @ rotation - np.eye(3)).max())
    if (
        orthogonality > RIGID_TOLERANCE
        or np.linalg.det(rotation) < 0
        or not np.allclose(pose[3], [0.0, 0.0, 0.0, 1.0], atol=RIGID_TOLERANCE)
    ):
        raise CalibrationError(
            f"{what} is not a rigid transform (rotation off orthonormal by {orthogonality:.3g}, "
            f"det {np.linalg.det(rotation):.3g}, last row {pose[3].tolist()}); recalibrate"
        )
    return pose


def camera_mount(value: object, what: str) -> np.ndarray:
    """`value` as tool_T_cam: a rigid transform that puts the camera on the hand, not metres away
    (a solve from bad views, or a typo in the file, would aim every push there)."""
    pose = rigid_pose(value, what)
    offset = float(np.linalg.norm(pose[:3, 3]))
    if offset > MAX_CAMERA_OFFSET_M:
        raise CalibrationError(
            f"{what} puts the camera {offset:.3g} m from the flange (a hand-mounted camera is within "
            f"{MAX_CAMERA_OFFSET_M} m); recalibrate"
        )
    return pose


def load_calibration(path: str | Path) -> tuple[CameraIntrinsics, np.ndarray]:
    path = Path(path)
    if path.is_dir():
        raise CalibrationError(f"{path} is a folder; give the calibration file `mword calibrate` wrote")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        intrinsics = CameraIntrinsics.from_dict(data["intrinsics"], f"{path}: intrinsics")
        raw_tool_T_cam = data["tool_T_cam"]
    except (OSError, UnicodeDecodeError, KeyError, ValueError, TypeError) as error:
        raise CalibrationError(f"{path}: not a calibration file from `mword calibrate` ({error})") from None
    return intrinsics, camera_mount(raw_tool_T_cam, f"{path}: tool_T_cam")


def load_views(folder: str | Path) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """A saved capture: `poses.json` = [{"image": "view_00.png", "base_T_tool": 4×4}, ...]."""
    folder = Path(folder)
    index = folder / "poses.json"
    if not index.is_file():
        raise CalibrationError(f"{folder}: no poses.json (a list of {{'image', 'base_T_tool'}} entries)")
    try:
        entries = json.loads(index.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as error:
        raise CalibrationError(f"{index}: not readable JSON ({error})") from None
    if not isinstance(entries, list):
        raise CalibrationError(f"{index}: must be a list of {{'image', 'base_T_tool'}} entries")
    images, poses = [], []
    for number, entry in enumerate(entries):
        if (
            not isinstance(entry, dict)
            or not isinstance(entry.get("image"), str)
            or "base_T_tool" not in entry
        ):
            raise CalibrationError(
                f"{index}: view {number} needs an 'image' file name and a 'base_T_tool' 4×4"
            )
        image_path = folder / entry["image"]
        image = (
            cv2.imdecode(np.fromfile(image_path, np.uint8), cv2.IMREAD_COLOR)
            if image_path.is_file()
            else None
        )
        if image is None:
            raise CalibrationError(f"{index}: view {number} image {entry['image']} is missing or unreadable")
        images.append(image)
        poses.append(rigid_pose(entry["base_T_tool"], f"{index}: view {number} base_T_tool"))
    return images, poses


def calibrate_from_views(
    images: list[np.ndarray],
    base_T_tools: list[np.ndarray],
    board: Chessboard,
    intrinsics: CameraIntrinsics | None,
    method: str = "park",
) -> tuple[CameraIntrinsics, HandEyeResult]:
    if intrinsics is None:
        intrinsics, _ = estimate_intrinsics(images, board)
    used_poses, targets, missed = [], [], []
    for number, (image, pose) in enumerate(zip(images, base_T_tools, strict=True)):
        corners = detect_corners(image, board)
        if corners is None:
            missed.append(number)
            continue
        used_poses.append(pose)
        targets.append(target_pose(corners, board, intrinsics))
    result = solve_hand_eye(used_poses, targets, method)
    if missed:
        result.warnings.append(f"the board was not found in views {missed}; they were left out")
    return intrinsics, result
