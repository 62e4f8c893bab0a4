import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robot.geometry import (
    CameraIntrinsics,
    GeometryError,
    invert_pose,
    look_down_pose,
    make_pose,
    pixels_to_plane,
    project_points,
)

D435_LIKE = CameraIntrinsics(1280, 720, 910.0, 908.0, 641.5, 362.3, (0.08, -0.15, 0.001, -0.0005, 0.05))


def test_the_principal_point_looks_straight_down_onto_the_point_below():
    intrinsics = CameraIntrinsics.from_fovy(720, 720, 50)
    pose = look_down_pose((0.5, 0.0, 0.75))
    point = pixels_to_plane(intrinsics, pose, np.array([[359.5, 359.5]]), 0.0)[0]
    assert point == pytest.approx([0.5, 0.0, 0.0])
    # image right is +x, image down is −y; one pixel at 0.75 m is 0.75/f metres
    right_down = pixels_to_plane(intrinsics, pose, np.array([[359.5 + 100, 359.5 + 100]]), 0.0)[0]
    step = 100 * 0.75 / intrinsics.fx
    assert right_down == pytest.approx([0.5 + step, -step, 0.0])


def test_fovy_gives_the_focal_length():
    intrinsics = CameraIntrinsics.from_fovy(720, 720, 90)
    assert intrinsics.fx == pytest.approx(360)
    assert intrinsics.K[0, 2] == pytest.approx(359.5)


@settings(max_examples=60, deadline=None)
@given(
    st.floats(-0.3, 0.3),
    st.floats(-0.3, 0.3),
    st.floats(-np.pi, np.pi),
    st.floats(0.4, 1.0),
    st.floats(0.0, 0.05),
)
def test_pixel_to_table_to_pixel_round_trip_with_distortion_and_tilt(tilt_x, tilt_y, yaw, height, plane_z):
    rotation, _ = cv2.Rodrigues(np.array([tilt_x, tilt_y, yaw]))
    pose = look_down_pose((0.5, 0.1, height))
    pose = make_pose(pose[:3, :3] @ rotation, pose[:3, 3])
    pixels = np.array([[100.0, 80.0], [640.0, 360.0], [1200.0, 650.0], [400.0, 500.0]])
    points = pixels_to_plane(D435_LIKE, pose, pixels, plane_z)
    assert np.allclose(points[:, 2], plane_z)
    assert np.allclose(project_points(D435_LIKE, pose, points), pixels, atol=0.05)


def test_eye_in_hand_chain_is_base_T_tool_times_tool_T_cam():
    base_T_tool = make_pose(np.diag([1.0, -1.0, -1.0]), [0.45, 0.05, 0.6])
    tool_T_cam = make_pose(cv2.Rodrigues(np.array([0.0, 0.0, np.pi / 2]))[0], [0.05, 0.0, 0.03])
    base_T_cam = base_T_tool @ tool_T_cam
    assert np.allclose(invert_pose(base_T_cam) @ base_T_cam, np.eye(4))
    intrinsics = CameraIntrinsics.from_fovy(640, 480, 42)
    point = pixels_to_plane(intrinsics, base_T_cam, np.array([[319.5, 239.5]]), 0.0)[0]
    assert point[:2] == pytest.approx(base_T_cam[:2, 3])  # camera looks straight down


def test_a_table_behind_the_camera_is_an_error():
    intrinsics = CameraIntrinsics.from_fovy(720, 720, 50)
    with pytest.raises(GeometryError, match="behind the camera"):
        pixels_to_plane(intrinsics, look_down_pose((0.5, 0.0, 0.75)), np.array([[10.0, 10.0]]), 1.0)


def test_intrinsics_round_trip_through_a_dict():
    assert CameraIntrinsics.from_dict(D435_LIKE.to_dict()) == D435_LIKE
