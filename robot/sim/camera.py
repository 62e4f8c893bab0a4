"""The simulated top-down camera: MuJoCo's offscreen renderer as a `Camera`.

The sun casts a soft shadow (`bulbradius`) of the finger only: the cloth's shadow on itself put
blotchy stripes along the mesh's triangle diagonals and the table's on itself rows of dots.
Shadows double the render time on a software GL, so they are drawn only while the finger's shadow
can fall in view; an observation (finger at home) pays for them only when the sun throws the home
finger's shadow into the view.

Each frame gets mild sensor noise (σ ≈ 2 grey levels, like a RealSense colour stream in room
light) cut from one fixed noise tile at an offset taken from a checksum of the physics state: the
same state gives the same image bit for bit, a changed state gives different noise, and it costs
~2 ms instead of ~15 ms for fresh normal draws. The renderer's GL context belongs to the thread
that created it, so `read()` creates it lazily on first use in the calling thread and must keep
being called from that thread (the console renders from one frame thread).

With `depth` (the default) every frame also carries MuJoCo's metric depth render of the same scene
(`Renderer.enable_depth_rendering()`: z along the optical axis, metres, ~10 ms more per changed
frame), noise-free, for the wrinkle height (`perception.height`).
"""

from __future__ import annotations

import os
import threading
import time
import zlib

import mujoco
import numpy as np

from ..geometry import CameraIntrinsics, look_down_pose
from ..protocols import DeviceUnavailable, Frame
from .gl import DEBIAN_GL_PACKAGES
from .world import SimWorld

NOISE_SIGMA = 2.0  # grey levels
NOISE_MARGIN = 64  # px the noise tile is larger than the frame on each axis: the offset range


def noise_tile(size: int) -> np.ndarray:
    rng = np.random.default_rng(4321)
    return np.round(rng.normal(0, NOISE_SIGMA, (size + NOISE_MARGIN, size + NOISE_MARGIN, 3))).astype(
        np.int16
    )


class SimCamera:
    def __init__(self, world: SimWorld, depth: bool = True) -> None:
        self.world = world
        self.depth = depth
        config = world.config
        self._intrinsics = CameraIntrinsics.from_fovy(
            config.image_size, config.image_size, config.camera_fovy
        )
        self.base_T_cam = look_down_pose((*config.cloth_center, config.camera_height))
        self._renderer: mujoco.Renderer | None = None
        self._owner: int | None = None
        self._index = 0
        self._last: Frame | None = None
        self._last_version = -1
        self._noise = noise_tile(config.image_size)

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return self._intrinsics

    def _ensure_renderer(self) -> mujoco.Renderer:
        if self._renderer is None:
            size = self.world.config.image_size
            try:
                self._renderer = mujoco.Renderer(self.world.model, size, size)
            except Exception as error:  # mujoco raises FatalError or RuntimeError depending on backend
                raise DeviceUnavailable(
                    f"MuJoCo could not open an offscreen GL context ({error}); install Debian's "
                    f"{DEBIAN_GL_PACKAGES} and set MUJOCO_GL=egl or MUJOCO_GL=osmesa (it must be set "
                    f"before mujoco is first imported; importing `robot` first sets it; it is "
                    f"{os.environ.get('MUJOCO_GL')!r} now)"
                ) from error
            self._owner = threading.get_ident()
        elif self._owner != threading.get_ident():
            raise RuntimeError("SimCamera.read() must be called from the thread that first rendered")
        return self._renderer

    def read(self) -> Frame:
        """A render of the current state; while nothing moved the last render is returned again
        (same index), which keeps an idle console from spending half a core on identical frames."""
        return self._read(self.depth)

    def read_colour(self) -> Frame:
        """`read` without the depth render (a third of a frame's render time): for the live view,
        which shows frames and never measures them (robot.live)."""
        return self._read(False)

    def _read(self, depth: bool) -> Frame:
        renderer = self._ensure_renderer()
        self.world.reader_waiting.set()
        with self.world.lock:
            self.world.reader_waiting.clear()
            version = self.world.version
            last = self._last
            if last is not None and self._last_version == version and (last.depth_m is not None or not depth):
                return last
            renderer.update_scene(self.world.data, camera="top")
            finger = self.world.finger_position()
            sim_time = float(self.world.data.time)
            checksum = zlib.crc32(self.world.data.qpos.tobytes())
        self._set_shadows(renderer.scene, finger)
        rgb = self._add_noise(renderer.render(), checksum)
        depth_m = self._render_depth(renderer) if depth else None
        self._index += 1
        self._last_version = version
        self._last = Frame(
            image=np.ascontiguousarray(rgb[..., ::-1]),
            intrinsics=self._intrinsics,
            base_T_cam=self.base_T_cam,
            timestamp=sim_time if sim_time else time.time(),
            index=self._index,
            depth_m=depth_m,
        )
        return self._last

    def _set_shadows(self, scene: mujoco.MjvScene, finger: np.ndarray) -> None:
        """Shadows on only while the finger's shadow (cast along the sun onto the table) can be in
        view, and cast by the finger alone (a plane or flex shadowing itself shows acne)."""
        config, model = self.world.config, self.world.model
        sun = np.asarray(model.light_dir[model.light("sun").id], float)
        shadow = finger[:2] - sun[:2] / sun[2] * finger[2]
        reach = config.view_extent / 2 + 2 * config.finger_radius
        in_view = bool(np.all(np.abs(shadow - np.asarray(config.cloth_center)) < reach))
        scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = in_view
        ball = model.geom("ball").id
        for geom in scene.geoms[: scene.ngeom]:
            if not (geom.objtype == mujoco.mjtObj.mjOBJ_GEOM and geom.objid == ball):
                geom.castshadow = 0

    @staticmethod
    def _render_depth(renderer: mujoco.Renderer) -> np.ndarray:
        """The depth of the scene last updated (the same snapshot as the colour image)."""
        renderer.enable_depth_rendering()
        try:
            return renderer.render()
        finally:
            renderer.disable_depth_rendering()

    def _add_noise(self, rgb: np.ndarray, checksum: int) -> np.ndarray:
        row, col = checksum % NOISE_MARGIN, (checksum // NOISE_MARGIN) % NOISE_MARGIN
        height, width = rgb.shape[:2]
        noisy = rgb.astype(np.int16) + self._noise[row : row + height, col : col + width]
        return np.clip(noisy, 0, 255).astype(np.uint8)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
