"""A camera run in its own thread: the console's live view and the engine share one stream.

Some backends must be read from one thread (MuJoCo's GL context belongs to its creator; the
RealSense pipeline is best drained continuously), so one reader thread owns the camera.
`latest()` never blocks (the live view); `read()` waits for a frame whose capture began after
the call, so the engine never measures coverage on a picture taken before the push ended.

A camera whose depth is a separate render (`ColourOnRequest`: the simulated one) renders it only
for a frame some `read()` waits for: the live view shows colour alone, and the depth render was a
third of a live sim frame's cost. Frames read are always whole.
"""

from __future__ import annotations

import dataclasses
import threading
import time

from .geometry import CameraIntrinsics
from .protocols import Camera, ColourOnRequest, DeviceUnavailable, Frame
from .rig import Rig


class LiveCamera:
    def __init__(self, camera: Camera, fps: float = 30.0) -> None:
        self.camera = camera
        self.period = 1.0 / fps
        self._condition = threading.Condition()
        self._latest: Frame | None = None
        self._latest_began = -1.0
        self._latest_whole = False  # the latest frame has everything `read` gives (depth too)
        self._readers = 0  # `read` calls waiting for a frame
        self._colour_only = isinstance(camera, ColourOnRequest)
        self._error: BaseException | None = None
        self._running = True
        self._thread = threading.Thread(target=self._run, name="live-camera", daemon=True)
        self._thread.start()

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return self.camera.intrinsics

    def _run(self) -> None:
        try:
            while self._running:
                with self._condition:
                    began = time.monotonic()
                    whole = self._readers > 0 or not self._colour_only
                try:
                    if whole:
                        frame = self.camera.read()
                    else:
                        assert isinstance(self.camera, ColourOnRequest)
                        frame = self.camera.read_colour()
                except BaseException as error:  # surfaced to readers; the thread ends
                    with self._condition:
                        self._error = error
                        self._condition.notify_all()
                    return
                with self._condition:
                    self._latest, self._latest_began, self._latest_whole = frame, began, whole
                    self._condition.notify_all()
                time.sleep(max(0.0, self.period - (time.monotonic() - began)))
        finally:
            self.camera.close()  # in this thread: a GL context can only be released where it is current

    def latest(self) -> Frame | None:
        with self._condition:
            if self._error is not None:
                raise DeviceUnavailable(f"the camera stopped: {self._error}") from self._error
            return self._latest

    def read(self, timeout: float = 10.0) -> Frame:
        with self._condition:
            asked = time.monotonic()  # under the lock: a capture that began later counts this reader
            self._readers += 1
            try:
                ready = self._condition.wait_for(
                    lambda: (
                        self._error is not None
                        or (self._latest_began >= asked and self._latest_whole)
                        or not self._running
                    ),
                    timeout,
                )
            finally:
                self._readers -= 1
            if self._error is not None:
                raise DeviceUnavailable(f"the camera stopped: {self._error}") from self._error
            if not ready or self._latest is None:
                raise DeviceUnavailable(f"no new camera frame within {timeout:.0f} s")
            return self._latest

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=5)


def with_live_camera(rig: Rig, fps: float = 30.0) -> tuple[Rig, LiveCamera]:
    """The rig with its camera read through one `LiveCamera` (closing the rig closes both), and that
    live camera, for the console's view: the engine and the view then share one stream."""
    live = LiveCamera(rig.camera, fps)
    return dataclasses.replace(rig, camera=live), live
