"""An Intel RealSense (D435) as a `Camera`, through pyrealsense2 — live or from a recording.

- `query_devices()` runs before `pipeline.start()`, so a missing camera is reported in a fraction
  of a second (a bare `start()` takes ~15 s to fail).
- Intrinsics come from the colour stream profile (Brown–Conrady coefficients are OpenCV's
  k1, k2, p1, p2, k3). Pixels map onto the table plane through the calibrated pose; depth (on by
  default) is aligned to colour (`rs.align(rs.stream.color)`, so depth pixel = colour pixel, in
  the colour intrinsics) and scaled to metres for the wrinkle height (`Frame.depth_m`, 0 where
  the D435 has none). A recording without a depth stream gives frames without depth.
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
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from perception.errors import ConfigError

from .geometry import CameraIntrinsics
from .protocols import DeviceUnavailable, Frame

RECORDING_SUFFIXES = (".db3", ".bag")


def intrinsics_from_profile(profile) -> CameraIntrinsics:
    raw = profile.as_video_stream_profile().get_intrinsics()
    return CameraIntrinsics(
        int(raw.width),
        int(raw.height),
        float(raw.fx),
        float(raw.fy),
        float(raw.ppx),
        float(raw.ppy),
        tuple(float(c) for c in raw.coeffs),
    )


@dataclass(frozen=True)
class RealSenseConfig:
    """The live colour stream (the D435 serves 1280×720 at 30 fps) and how long a frame may take."""

    width: int = 1280
    height: int = 720
    fps: int = 30
    serial: str | None = None
    timeout_s: float = 2.0
    depth: bool = True  # stream depth at the colour size (the D435 serves 1280×720 z16 at 30 fps)

    def __post_init__(self) -> None:
        if not (
            0 < self.width <= 4096 and 0 < self.height <= 4096 and 0 < self.fps <= 300 and self.timeout_s > 0
        ):
            raise ConfigError(
                f"RealSense: need a positive size up to 4096 px, fps up to 300 and a positive "
                f"timeout, got {self.width}×{self.height} at {self.fps} fps, {self.timeout_s} s"
            )


class RealSenseCamera:
    def __init__(
        self,
        config: RealSenseConfig = RealSenseConfig(),
        recording: str | Path | None = None,
        pose: Callable[[], np.ndarray] | None = None,
    ) -> None:
        try:
            import pyrealsense2 as rs
        except ImportError as error:  # the wheel links libusb, which a bare machine may lack
            raise DeviceUnavailable(
                f"pyrealsense2 cannot load ({error}); install libusb "
                "(apt-get install libusb-1.0-0) or run .ci/setup"
            ) from error

        self._rs = rs
        self.pose = pose
        self.timeout_ms = int(config.timeout_s * 1000)
        context = rs.context()
        self.pipeline: Any = None
        self.playback: Any = None
        self._sensors: list = []  # a recording's sensors, streamed without a pipeline
        self._depth_scale: float | None = None  # metres per z16 unit, when depth is streamed
        self._align = rs.align(rs.stream.color)
        if recording is not None:
            streams = self._open_recording(context, Path(recording))
        else:
            streams = self._open_camera(context, config)
        self._intrinsics = intrinsics_from_profile(
            next(s for s in streams if s.stream_type() == rs.stream.color)
        )
        self._condition = threading.Condition()
        self._latest: Frame | None = None
        self._taken = -1
        self._ended: str | None = None
        self._running = True
        self._thread = threading.Thread(target=self._reader, name="realsense", daemon=True)
        self._thread.start()

    def _open_camera(self, context, config: RealSenseConfig):
        rs = self._rs
        devices = context.query_devices()
        if len(devices) == 0:
            raise DeviceUnavailable(
                "no RealSense camera is connected (query_devices() found none); plug the "
                "D435 into a USB 3 port, or play a recording with --camera FILE.db3"
            )
        streams = rs.config()
        if config.serial is not None:
            streams.enable_device(config.serial)
        streams.enable_stream(rs.stream.color, config.width, config.height, rs.format.bgr8, config.fps)
        if config.depth:
            streams.enable_stream(rs.stream.depth, config.width, config.height, rs.format.z16, config.fps)
        self.source = devices[0].get_info(rs.camera_info.name)
        pipeline = self.pipeline = rs.pipeline(context)
        try:
            profile = pipeline.start(streams)
        except RuntimeError as error:
            raise DeviceUnavailable(f"the RealSense pipeline did not start ({error})") from error
        self._wait_for_frames = pipeline.wait_for_frames
        if config.depth:
            self._depth_scale = float(profile.get_device().first_depth_sensor().get_depth_scale())
        return list(profile.get_streams())

    def _open_recording(self, context, path: Path):
        """Plays through the device's own sensors into a syncer rather than a pipeline: a pipeline
        starts playback in real time, and frames played before `set_real_time(False)` can take
        effect are dropped (frame 0 was lost in 9 of 20 playbacks that way)."""
        rs = self._rs
        if not path.is_file() or path.suffix.lower() not in RECORDING_SUFFIXES:
            raise DeviceUnavailable(
                f"{path}: not a RealSense recording ({', '.join(RECORDING_SUFFIXES)} file)"
            )
        try:
            device = context.load_device(str(path))
        except RuntimeError as error:
            raise DeviceUnavailable(f"{path}: the recording cannot be read ({error})") from error
        self.source = str(path)
        playback = self.playback = device.as_playback()
        playback.set_real_time(False)  # deliver every recorded frame, in order, as fast as it is read
        syncer = rs.syncer()
        self._sensors = list(device.query_sensors())
        streams = []
        for sensor in self._sensors:
            if sensor.is_depth_sensor():
                self._depth_scale = float(sensor.as_depth_sensor().get_depth_scale())
            profiles = sensor.get_stream_profiles()
            sensor.open(profiles)
            sensor.start(syncer)
            streams.extend(profiles)
        self._wait_for_frames = syncer.wait_for_frames
        return streams

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return self._intrinsics

    def _reader(self) -> None:
        index = 0
        while self._running:
            try:
                frames = self._wait_for_frames(self.timeout_ms)
            except RuntimeError as error:
                if (
                    self._running
                    and self.playback is not None
                    and self.playback.current_status() != self._rs.playback_status.stopped
                ):
                    continue  # a busy machine can take longer than the timeout to play the next frame
                with self._condition:
                    self._ended = (
                        "the recording has ended"
                        if self.playback is not None
                        else f"the camera stopped delivering frames ({error})"
                    )
                    self._condition.notify_all()
                return
            color, depth_m = self._color_and_depth(frames)
            if not color:
                continue
            frame = Frame(
                image=np.asanyarray(color.get_data()).copy(),
                intrinsics=self._intrinsics,
                base_T_cam=self.pose() if self.pose else np.eye(4),
                timestamp=time.time(),
                index=index,
                depth_m=depth_m,
            )
            index += 1
            with self._condition:
                self._latest = frame
                self._condition.notify_all()
            if self.playback is not None:  # a recording is read at the pace it is consumed
                with self._condition:
                    self._condition.wait_for(partial(self._consumed, frame.index))

    def _color_and_depth(self, frames) -> tuple[Any, np.ndarray | None]:
        """The colour frame and, when the set holds depth too, that depth aligned to it in metres."""
        if self._depth_scale is None or not (frames.get_depth_frame() and frames.get_color_frame()):
            return frames.get_color_frame(), None
        aligned = self._align.process(frames)
        raw = np.asanyarray(aligned.get_depth_frame().get_data())
        return aligned.get_color_frame(), raw.astype(np.float32) * np.float32(self._depth_scale)

    def _consumed(self, index: int) -> bool:
        return self._taken >= index or not self._running

    def read(self) -> Frame:
        """The newest frame not yet returned (blocking until it arrives)."""
        with self._condition:
            ready = self._condition.wait_for(
                lambda: (
                    (self._latest is not None and self._latest.index > self._taken) or self._ended is not None
                ),
                timeout=self.timeout_ms / 1000 + 1,
            )
            if self._latest is not None and self._latest.index > self._taken:
                self._taken = self._latest.index
                self._condition.notify_all()
                return self._latest
            raise DeviceUnavailable(
                self._ended or ("no frame from the RealSense" if not ready else "no frame")
            )

    def close(self) -> None:
        self._running = False
        with self._condition:
            self._condition.notify_all()
        self._thread.join(timeout=3)
        try:
            if self.pipeline is not None:
                self.pipeline.stop()
            for sensor in self._sensors:
                sensor.stop()
                sensor.close()
        except RuntimeError:
            pass
