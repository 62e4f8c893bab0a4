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


def make_recording(path, count=5):
    device = rs.software_device()
    sensor = device.add_sensor("Color")
    intrinsics = rs.intrinsics()
    intrinsics.width, intrinsics.height = WIDTH, HEIGHT
    intrinsics.fx, intrinsics.fy, intrinsics.ppx, intrinsics.ppy = 50.0, 51.0, 31.5, 23.5
    intrinsics.model = rs.distortion.brown_conrady
    intrinsics.coeffs = [0.1, -0.05, 0.0, 0.0, 0.0]
    stream = rs.video_stream()
    stream.type, stream.index, stream.uid = rs.stream.color, 0, 0
    stream.width, stream.height, stream.fps, stream.bpp, stream.fmt = WIDTH, HEIGHT, 30, 3, rs.format.bgr8
    stream.intrinsics = intrinsics
    profile = sensor.add_video_stream(stream)
    recorder = rs.recorder(str(path), device)
    sensor.open(profile)
    sensor.start(rs.frame_queue())
    for i in range(count):
        frame = rs.software_video_frame()
        frame.pixels = np.full((HEIGHT, WIDTH, 3), i * 40, np.uint8)
        frame.bpp, frame.stride, frame.timestamp = 3, WIDTH * 3, i * 33.3
        frame.domain, frame.frame_number = rs.timestamp_domain.hardware_clock, i
        frame.profile = profile.as_video_stream_profile()
        sensor.on_video_frame(frame)
        time.sleep(0.03)
    sensor.stop()
    sensor.close()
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
