"""Folder camera and the threaded live camera, without hardware."""

import json
import time

import cv2
import numpy as np
import pytest

from robot.folder_camera import FolderCamera, FolderCameraConfig
from robot.geometry import CameraIntrinsics
from robot.live import LiveCamera
from robot.protocols import Camera, DeviceUnavailable


def write_frames(folder, count=4, size=(48, 64)):
    for i in range(count):
        cv2.imwrite(str(folder / f"{i:03d}.png"), np.full((*size, 3), i * 40, np.uint8))


def test_a_folder_plays_in_name_order_at_its_frame_rate(tmp_path):
    write_frames(tmp_path)
    (tmp_path / "notes.txt").write_text("ignored")
    camera = FolderCamera(tmp_path, FolderCameraConfig(fps=20, loop=True))
    assert isinstance(camera, Camera)
    began = time.monotonic()
    values = [int(camera.read().image[0, 0, 0]) for _ in range(6)]
    assert values == [0, 40, 80, 120, 0, 40]
    assert time.monotonic() - began >= 5 / 20 - 0.02
    assert "assumed" in camera.intrinsics_source


def test_folder_intrinsics_come_from_the_calibration_file(tmp_path):
    write_frames(tmp_path, 1)
    intrinsics = CameraIntrinsics(64, 48, 50.0, 51.0, 31.5, 23.5, (0.1, 0.0, 0.0, 0.0, 0.0))
    (tmp_path / "intrinsics.json").write_text(json.dumps(intrinsics.to_dict()))
    assert FolderCamera(tmp_path).intrinsics == intrinsics


def test_a_finished_or_missing_folder_is_a_clear_error(tmp_path):
    with pytest.raises(DeviceUnavailable, match="does not exist"):
        FolderCamera(tmp_path / "nope")
    with pytest.raises(DeviceUnavailable, match="no images"):
        FolderCamera(tmp_path)
    write_frames(tmp_path, 2)
    camera = FolderCamera(tmp_path, FolderCameraConfig(fps=100, loop=False))
    camera.read(), camera.read()
    with pytest.raises(DeviceUnavailable, match="all 2 images played"):
        camera.read()


def test_live_camera_reads_wait_for_a_fresh_frame_and_surface_errors(tmp_path):
    write_frames(tmp_path, 3)
    live = LiveCamera(FolderCamera(tmp_path, FolderCameraConfig(fps=50, loop=False)), fps=50)
    try:
        first = live.read()
        second = live.read()
        assert second.index > first.index
        with pytest.raises(DeviceUnavailable, match="camera stopped"):
            for _ in range(5):
                live.read(timeout=2)
    finally:
        live.close()


def test_the_live_sim_camera_renders_depth_only_for_frames_read():
    """The live view shows colour; the depth render (a third of a sim frame) is made only for a
    frame the engine reads, and every frame read has it."""
    from robot.live import with_live_camera
    from robot.sim.rig import open_sim_rig

    from .headless import wait_for

    rig, live = with_live_camera(open_sim_rig())
    try:
        shown = wait_for(live.latest, what="a live frame")
        assert shown.depth_m is None
        read = live.read()
        assert read.depth_m is not None and read.depth_m.shape == read.image.shape[:2]
    finally:
        rig.close()
