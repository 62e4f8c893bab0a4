"""A directory of images (or one session's frames) played as a `Camera`.

For offline analysis of real data and for replaying a recorded stream at its frame rate. The
images play in name order; the intrinsics come from a calibration file beside them
(`intrinsics.json`, as `mword calibrate` writes), else from an assumed field of view, which is
said in `intrinsics_source`.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from perception.errors import ConfigError

from .geometry import CameraIntrinsics, look_down_pose
from .image_files import ImageFileError, read_image
from .protocols import DeviceUnavailable, Frame

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


@dataclass(frozen=True)
class FolderCameraConfig:
    """How a folder plays: its frame rate, whether it starts over, and the field of view assumed
    when no intrinsics.json lies beside the images (the D435's colour camera, vertical)."""

    fps: float = 30.0
    loop: bool = True
    preload: bool = True
    assumed_fovy_deg: float = 42.5

    def __post_init__(self) -> None:
        if not 0 < self.fps <= 1000 or not 1 <= self.assumed_fovy_deg <= 170:
            raise ConfigError(
                f"folder camera: fps must be in (0, 1000] and the field of view 1–170°, got "
                f"fps={self.fps}, assumed_fovy_deg={self.assumed_fovy_deg}"
            )


class FolderCamera:
    def __init__(
        self,
        folder: str | Path,
        config: FolderCameraConfig = FolderCameraConfig(),
        base_T_cam: np.ndarray | None = None,
    ) -> None:
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise DeviceUnavailable(f"camera folder {self.folder} does not exist")
        self.paths = sorted(p for p in self.folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not self.paths:
            raise DeviceUnavailable(
                f"camera folder {self.folder} holds no images ({', '.join(IMAGE_SUFFIXES)})"
            )
        self.config = config
        self.period = 1.0 / config.fps
        self._cache = [self._load(p) for p in self.paths] if config.preload else None
        first = self._cache[0] if self._cache else self._load(self.paths[0])
        self._intrinsics, self.intrinsics_source = self._find_intrinsics(first.shape[1], first.shape[0])
        self.base_T_cam = base_T_cam if base_T_cam is not None else look_down_pose((0.5, 0.0, 0.75))
        self._next = 0
        self._due = time.monotonic()

    @staticmethod
    def _load(path: Path) -> np.ndarray:
        try:
            return read_image(path, cv2.IMREAD_COLOR)
        except ImageFileError as error:
            raise DeviceUnavailable(str(error)) from None

    def _find_intrinsics(self, width: int, height: int) -> tuple[CameraIntrinsics, str]:
        calibration = self.folder / "intrinsics.json"
        if calibration.is_file():
            try:
                data = json.loads(calibration.read_text(encoding="utf-8"))
            except (OSError, ValueError) as error:
                raise DeviceUnavailable(f"{calibration}: not readable JSON ({error})") from None
            return CameraIntrinsics.from_dict(data, str(calibration)), str(calibration)
        fovy = self.config.assumed_fovy_deg
        return CameraIntrinsics.from_fovy(width, height, fovy), f"assumed {fovy}° vertical FOV"

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return self._intrinsics

    def read(self) -> Frame:
        """The next image, paced to `fps` (blocking until it is due)."""
        if self._next >= len(self.paths):
            if not self.config.loop:
                raise DeviceUnavailable(f"camera folder {self.folder}: all {len(self.paths)} images played")
            self._next = 0
        delay = self._due - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        self._due = max(self._due + self.period, time.monotonic())
        index = self._next
        self._next += 1
        image = self._cache[index] if self._cache is not None else self._load(self.paths[index])
        return Frame(
            image=image,
            intrinsics=self._intrinsics,
            base_T_cam=self.base_T_cam,
            timestamp=time.time(),
            index=index,
        )

    def close(self) -> None:
        self._cache = None
