"""Shortening a push to the longest one the safety checks allow."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from robot.protocols import TargetRefused
from robot.workspace import Workspace, longest_allowed_push, push_waypoints

BOX = Workspace(lower=(0.25, -0.35, 0.0), upper=(0.80, 0.35, 0.45))


def box_check(point, direction, distance):
    BOX.check(push_waypoints(point, direction, distance, lift=0.05), "push waypoint")


def test_an_allowed_push_keeps_its_distance():
    assert longest_allowed_push(box_check, np.array([0.5, 0.0, 0.02]), np.array([1.0, 0.0]), 0.087) == 0.087


def test_a_push_leaving_the_box_stops_at_its_wall():
    distance = longest_allowed_push(box_check, np.array([0.30, 0.0, 0.02]), np.array([-1.0, 0.0]), 0.087)
    assert 0.05 - 0.002 <= distance <= 0.05


@pytest.mark.parametrize("start_x,min_fraction", [(0.20, 0.5), (0.27, 0.5), (0.30, 1.0)])
def test_the_first_refusal_is_raised_when_too_little_is_left(start_x, min_fraction):
    with pytest.raises(TargetRefused, match="outside the workspace"):
        longest_allowed_push(box_check, np.array([start_x, 0.0, 0.02]), np.array([-1.0, 0.0]), 0.087, min_fraction)


@given(x=st.floats(0.26, 0.79), y=st.floats(-0.34, 0.34), angle=st.floats(0, 2 * np.pi), distance=st.floats(0.01, 0.3))
def test_whatever_is_returned_passes_the_check_and_is_not_needlessly_short(x, y, angle, distance):
    point, direction = np.array([x, y, 0.02]), np.array([np.cos(angle), np.sin(angle)])
    try:
        allowed = longest_allowed_push(box_check, point, direction, distance)
    except TargetRefused:
        with pytest.raises(TargetRefused):
            box_check(point, direction, distance / 2)
        return
    box_check(point, direction, allowed)
    assert allowed <= distance
    if allowed < distance:
        with pytest.raises(TargetRefused):
            box_check(point, direction, allowed + 0.002 + 1e-9)
