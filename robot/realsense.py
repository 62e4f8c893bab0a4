"""An Intel RealSense (D435) as a `Camera`, through pyrealsense2 — live or from a recording.

- `query_devices()` runs before `pipeline.start()`, so a missing camera is reported in a fraction
  of a second (a bare `start()` takes ~15 s to fail).
- Intrinsics come from the colour stream profile (Brown–Conrady coefficients are OpenCV's
  k1, k2, p1, p2, k3); depth, when enabled, is aligned to colour and given in metres.
- A background thread drains the pipeline and keeps the latest frame, so `read()` never returns
  a stale frame from the driver's queue.
- A recorded `.db3` (or older `.bag`) file plays as the camera, every frame in order.

The camera is on the end-effector: `pose` gives base_T_cam at capture (base_T_tool · tool_T_cam);
without it the pose is the identity (pixels only).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .geometry import CameraIntrinsics
from .protocols import DeviceUnavailable, Frame

RECORDING_SUFFIXES = (".db3", ".bag")


def intrinsics_from_profile(profile) -> CameraIntrinsics:
    raw = profile.as_video_stream_profile().get_intrinsics()
    return CameraIntrinsics(int(raw.width), int(raw.height), float(raw.fx), float(raw.fy), float(raw.ppx),
                            float(raw.ppy), tuple(float(c) for c in raw.coeffs))


class RealSenseCamera:
    def __init__(self, width: int = 1280, height: int = 720, fps: int = 30, depth: bool = True,
                 recording: str | Path | None = None, serial: str | None = None,
                 pose: Callable[[], np.ndarray] | None = None, timeout_s: float = 2.0) -> None:
        import pyrealsense2 as rs

        self._rs = rs
        self.pose = pose
        self.timeout_ms = int(timeout_s * 1000)
        context = rs.context()
        config = rs.config()
        if recording is not None:
            path = Path(recording)
            if not path.is_file() or path.suffix.lower() not in RECORDING_SUFFIXES:
                raise DeviceUnavailable(f"{path}: not a RealSense recording ({', '.join(RECORDING_SUFFIXES)} file)")
            config.enable_device_from_file(str(path), repeat_playback=False)
            self.source = str(path)
        else:
            devices = context.query_devices()
            if len(devices) == 0:
                raise DeviceUnavailable("no RealSense camera is connected (query_devices() found none); plug the "
                                        "D435 into a USB 3 port, or play a recording with --camera FILE.db3")
            if serial is not None:
                config.enable_device(serial)
            config.enable_stream(rs.stream.color, width, height, rs.format.bgr8, fps)
            if depth:
                config.enable_stream(rs.stream.depth, width, height, rs.format.z16, fps)
            self.source = devices[0].get_info(rs.camera_info.name)
        self.pipeline = rs.pipeline(context)
        try:
            profile = self.pipeline.start(config)
        except RuntimeError as error:
            raise DeviceUnavailable(f"the RealSense pipeline did not start ({error})") from error
        device = profile.get_device()
        self.playback = device.as_playback() if recording is not None else None
        if self.playback is not None:
            self.playback.set_real_time(False)  # deliver every recorded frame, in order
        self._intrinsics = intrinsics_from_profile(profile.get_stream(rs.stream.color))
        has_depth = any(s.stream_type() == rs.stream.depth for s in profile.get_streams())
        self.depth_scale = device.first_depth_sensor().get_depth_scale() if has_depth else None
        self.align = rs.align(rs.stream.color) if has_depth else None
        self._condition = threading.Condition()
        self._latest: Frame | None = None
        self._taken = -1
        self._ended: str | None = None
        self._running = True
        self._thread = threading.Thread(target=self._reader, name="realsense", daemon=True)
        self._thread.start()

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return self._intrinsics

    def _reader(self) -> None:
        index = 0
        while self._running:
            try:
                frames = self.pipeline.wait_for_frames(self.timeout_ms)
            except RuntimeError as error:
                with self._condition:
                    self._ended = ("the recording has ended" if self.playback is not None
                                   else f"the camera stopped delivering frames ({error})")
                    self._condition.notify_all()
                return
            if self.align is not None:
                frames = self.align.process(frames)
            color = frames.get_color_frame()
            if not color:
                continue
            depth = None
            if self.align is not None and frames.get_depth_frame():
                depth = np.asanyarray(frames.get_depth_frame().get_data()).astype(np.float32) * self.depth_scale
            frame = Frame(image=np.asanyarray(color.get_data()).copy(), intrinsics=self._intrinsics,
                          base_T_cam=self.pose() if self.pose else np.eye(4), timestamp=time.time(),
                          index=index, depth=depth)
            index += 1
            with self._condition:
                self._latest = frame
                self._condition.notify_all()
            if self.playback is not None:  # a recording is read at the pace it is consumed
                with self._condition:
                    self._condition.wait_for(lambda: self._taken >= frame.index or not self._running)

    def read(self) -> Frame:
        """The newest frame not yet returned (blocking until it arrives)."""
        with self._condition:
            ready = self._condition.wait_for(
                lambda: (self._latest is not None and self._latest.index > self._taken) or self._ended is not None,
                timeout=self.timeout_ms / 1000 + 1)
            if self._latest is not None and self._latest.index > self._taken:
                self._taken = self._latest.index
                self._condition.notify_all()
                return self._latest
            raise DeviceUnavailable(self._ended or ("no frame from the RealSense" if not ready else "no frame"))

    def close(self) -> None:
        self._running = False
        with self._condition:
            self._condition.notify_all()
        self._thread.join(timeout=3)
        try:
            self.pipeline.stop()
        except RuntimeError:
            pass
