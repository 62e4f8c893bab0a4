"""The RealSense camera code, without a camera: a recording made with rs.software_device +
rs.recorder is played back through the real `RealSenseCamera`."""

import time

import numpy as np
import pyrealsense2 as rs
import pytest

from robot.geometry import make_pose
from robot.protocols import Camera, DeviceUnavailable
from robot.realsense import RealSenseCamera, RealSenseConfig

WIDTH, HEIGHT = 64, 48


def stream_intrinsics(distortion=(0.1, -0.05, 0.0, 0.0, 0.0)):
    intrinsics = rs.intrinsics()
    intrinsics.width, intrinsics.height = WIDTH, HEIGHT
    intrinsics.fx, intrinsics.fy, intrinsics.ppx, intrinsics.ppy = 50.0, 51.0, 31.5, 23.5
    intrinsics.model = rs.distortion.brown_conrady
    intrinsics.coeffs = list(distortion)
    return intrinsics


def make_recording(path, count=5, depth_mm=None):
    """Colour frames of grey i·40; with `depth_mm`, a depth sensor (1 mm units, the D435's) beside
    it whose frame i reads depth_mm + i everywhere, registered to colour with identity extrinsics."""
    device = rs.software_device()
    sensor = device.add_sensor("Color")
    stream = rs.video_stream()
    stream.type, stream.index, stream.uid = rs.stream.color, 0, 0
    stream.width, stream.height, stream.fps, stream.bpp, stream.fmt = WIDTH, HEIGHT, 30, 3, rs.format.bgr8
    stream.intrinsics = stream_intrinsics()
    profile = sensor.add_video_stream(stream)
    streams = [(sensor, profile, 3, lambda i: np.full((HEIGHT, WIDTH, 3), i * 40, np.uint8))]
    if depth_mm is not None:
        depth_sensor = device.add_sensor("Depth")
        depth_sensor.add_read_only_option(rs.option.depth_units, 0.001)
        depth = rs.video_stream()
        depth.type, depth.index, depth.uid = rs.stream.depth, 0, 1
        depth.width, depth.height, depth.fps, depth.bpp, depth.fmt = WIDTH, HEIGHT, 30, 2, rs.format.z16
        depth.intrinsics = stream_intrinsics(distortion=(0.0,) * 5)  # a D435 depth stream is undistorted
        depth_profile = depth_sensor.add_video_stream(depth)
        identity = rs.extrinsics()
        identity.rotation, identity.translation = [1, 0, 0, 0, 1, 0, 0, 0, 1], [0, 0, 0]
        depth_profile.register_extrinsics_to(profile, identity)
        streams.append(
            (depth_sensor, depth_profile, 2, lambda i: np.full((HEIGHT, WIDTH), depth_mm + i, np.uint16))
        )
    recorder = rs.recorder(str(path), device)
    queue = rs.frame_queue()
    for source, source_profile, _, _ in streams:
        source.open(source_profile)
        source.start(queue)
    for i in range(count):
        for source, source_profile, bpp, pixels in streams:
            frame = rs.software_video_frame()
            frame.pixels = pixels(i)
            frame.bpp, frame.stride, frame.timestamp = bpp, WIDTH * bpp, i * 33.3
            frame.domain, frame.frame_number = rs.timestamp_domain.hardware_clock, i
            frame.profile = source_profile.as_video_stream_profile()
            source.on_video_frame(frame)
        time.sleep(0.03)
    for source, _, _, _ in streams:
        source.stop()
        source.close()
    del recorder


def test_a_recording_plays_back_through_the_real_camera_code(tmp_path):
    path = tmp_path / "cloth.db3"
    make_recording(path)
    pose = make_pose(np.diag([1.0, -1.0, -1.0]), [0.5, 0.0, 0.6])
    camera = RealSenseCamera(RealSenseConfig(timeout_s=1.0), recording=path, pose=lambda: pose)
    try:
        assert isinstance(camera, Camera)
        intrinsics = camera.intrinsics
        assert (intrinsics.width, intrinsics.height) == (WIDTH, HEIGHT)
        assert (intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy) == (50.0, 51.0, 31.5, 23.5)
        assert intrinsics.distortion[:2] == pytest.approx((0.1, -0.05))
        values = []
        for _ in range(5):
            frame = camera.read()
            assert frame.image.shape == (HEIGHT, WIDTH, 3)
            assert np.array_equal(frame.base_T_cam, pose)
            values.append(int(frame.image[0, 0, 0]))
        assert values == [0, 40, 80, 120, 160]
        with pytest.raises(DeviceUnavailable, match="recording has ended"):
            camera.read()
    finally:
        camera.close()


def test_recorded_depth_is_aligned_to_colour_and_in_metres(tmp_path):
    """Depth played back beside colour comes through `rs.align(rs.stream.color)` at the colour size,
    scaled by the depth sensor's units; a recording without depth gives frames without it."""
    path = tmp_path / "cloth-depth.db3"
    make_recording(path, count=4, depth_mm=700)
    camera = RealSenseCamera(RealSenseConfig(timeout_s=1.0), recording=path)
    try:
        frames = [camera.read() for _ in range(4)]
    finally:
        camera.close()
    assert [int(f.image[0, 0, 0]) for f in frames] == [0, 40, 80, 120]  # every colour frame, in order
    with_depth = [f for f in frames if f.depth_m is not None]
    assert len(with_depth) >= 2  # the syncer pairs colour with the depth nearest in time (not the first)
    for frame in with_depth:
        assert frame.depth_m.shape == frame.image.shape[:2] and frame.depth_m.dtype == np.float32
        centre = float(frame.depth_m[HEIGHT // 2, WIDTH // 2])
        assert min(abs(centre - (0.700 + i * 0.001)) for i in range(4)) < 1e-6  # 1 mm units → metres
        assert np.mean(frame.depth_m > 0) > 0.8  # remapping to the distorted colour leaves holes, marked 0
    make_recording(tmp_path / "colour.db3", count=1)
    camera = RealSenseCamera(RealSenseConfig(timeout_s=1.0), recording=tmp_path / "colour.db3")
    try:
        assert camera.read().depth_m is None
    finally:
        camera.close()


def test_a_missing_camera_is_reported_in_well_under_a_second():
    if len(rs.context().query_devices()) > 0:
        pytest.skip("a RealSense camera is connected to this machine")
    began = time.monotonic()
    with pytest.raises(DeviceUnavailable, match="no RealSense camera is connected"):
        RealSenseCamera()
    assert time.monotonic() - began < 1.0


def test_a_file_that_is_not_a_recording_is_refused(tmp_path):
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(DeviceUnavailable, match="not a RealSense recording"):
        RealSenseCamera(recording=tmp_path / "notes.txt")


def test_a_library_that_cannot_load_is_reported_as_an_unavailable_device(monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "pyrealsense2", None)  # import now raises ImportError
    with pytest.raises(DeviceUnavailable, match="libusb"):
        RealSenseCamera()
