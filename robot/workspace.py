"""Every target is checked here before anything moves: a workspace box, then Panda reachability.

Reachability uses panda-py's analytical IK offline (no robot needed): `ik()` can return NaN for
reachable low poses, so among `ik_full`'s four solutions the finite, in-limit one nearest the
reference configuration is taken. The tool points straight down; its yaw about the vertical is
free, because a ball finger pushes the same at any yaw. Searching the yaw matters: at the fixed
yaw of the start pose the arm cannot reach the table nearer than x ≈ 0.3 m in front of its base
(the sim's mWORD trials ended there 4 times in 8), at some yaw it reaches 0.25 m.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .geometry import make_pose
from .protocols import TargetRefused

TOOL_DOWN = np.diag([1.0, -1.0, -1.0])
JOINT_MARGIN = 0.02  # rad kept from every joint limit
TOOL_YAWS = tuple(np.pi / 4 * k for k in (0, 1, -1, 2, -2, 3, -3, 4))  # tried in this order


def tool_down(yaw: float = 0.0) -> np.ndarray:
    """Tool z straight down, turned by `yaw` (rad) about the base's vertical axis."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ TOOL_DOWN


@dataclass(frozen=True)
class Workspace:
    """Axis-aligned box (metres, robot base frame) the finger centre must stay inside."""

    lower: tuple[float, float, float] = (0.25, -0.35, 0.0)
    upper: tuple[float, float, float] = (0.80, 0.35, 0.45)

    def check(self, points: np.ndarray, what: str) -> None:
        for point in np.atleast_2d(points):
            outside = [axis for axis, (v, lo, hi) in enumerate(zip(point, self.lower, self.upper)) if not lo <= v <= hi]
            if outside:
                axes = ", ".join("xyz"[a] for a in outside)
                raise TargetRefused(
                    f"{what} at ({point[0]:.3f}, {point[1]:.3f}, {point[2]:.3f}) m is outside the workspace "
                    f"({axes} out of {self.lower}–{self.upper}); choose a point nearer the cloth's centre"
                )


def _default_reference() -> np.ndarray:
    from panda_py import constants

    return np.asarray(constants.JOINT_POSITION_START, float)


@dataclass(frozen=True)
class ReachPlan:
    """One tool yaw that reaches every waypoint, and the joint solution for each."""

    yaw: float
    joint_solutions: list[np.ndarray]

    @property
    def rotation(self) -> np.ndarray:
        return tool_down(self.yaw)


@dataclass
class PandaReach:
    """Offline IK for the finger centre: flange = ball centre + `finger_length` straight up."""

    finger_length: float = 0.16
    q_reference: np.ndarray = field(default_factory=_default_reference)
    yaws: tuple[float, ...] = TOOL_YAWS

    def flange_pose(self, finger_center: np.ndarray, yaw: float = 0.0) -> np.ndarray:
        return make_pose(tool_down(yaw), np.asarray(finger_center, float) + [0.0, 0.0, self.finger_length])

    def solve(self, finger_center: np.ndarray, q_near: np.ndarray | None = None, yaw: float = 0.0) -> np.ndarray | None:
        """Joint solution nearest `q_near` (default: the reference pose), or None if unreachable."""
        import panda_py
        from panda_py import constants

        q_near = self.q_reference if q_near is None else np.asarray(q_near, float)
        solutions = panda_py.ik_full(self.flange_pose(finger_center, yaw), q_near, float(q_near[6]))
        lower = np.asarray(constants.JOINT_LIMITS_LOWER) + JOINT_MARGIN
        upper = np.asarray(constants.JOINT_LIMITS_UPPER) - JOINT_MARGIN
        valid = [q for q in solutions if np.all(np.isfinite(q)) and np.all(q >= lower) and np.all(q <= upper)]
        if not valid:
            return None
        return min(valid, key=lambda q: float(np.linalg.norm(q - q_near)))

    def _chain(self, points: np.ndarray, yaw: float) -> list[np.ndarray] | None:
        """Solutions for each point in turn, each seeded from the last, so they lie on one branch."""
        solutions, q = [], self.q_reference
        for point in points:
            q = self.solve(point, q, yaw)
            if q is None:
                return None
            solutions.append(q)
        return solutions

    def check(self, points: np.ndarray, what: str) -> ReachPlan:
        """The first yaw (in `yaws` order) that reaches every point, or TargetRefused."""
        points = np.atleast_2d(np.asarray(points, float))
        for yaw in self.yaws:
            solutions = self._chain(points, yaw)
            if solutions is not None:
                return ReachPlan(float(yaw), solutions)
        for point in points:
            if all(self.solve(point, yaw=yaw) is None for yaw in self.yaws):
                raise TargetRefused(
                    f"{what} at ({point[0]:.3f}, {point[1]:.3f}, {point[2]:.3f}) m is out of the Panda's reach "
                    "with the tool pointing down; choose a point nearer the middle of the workspace"
                )
        raise TargetRefused(f"no single tool yaw reaches all {len(points)} {what}s; make the motion shorter")


def push_waypoints(point: np.ndarray, direction: np.ndarray, distance: float, lift: float) -> np.ndarray:
    """Finger-centre waypoints of a push: above start, on start, on end, above end."""
    point = np.asarray(point, float)
    horizontal = np.array([direction[0], direction[1], 0.0], float)
    norm = np.linalg.norm(horizontal)
    if norm < 1e-9:
        raise TargetRefused("the push direction is zero: give a direction with a horizontal component")
    if not np.isfinite(distance) or distance <= 0:
        raise TargetRefused(f"the push distance must be a positive number of metres, got {distance}")
    end = point + horizontal / norm * distance
    up = np.array([0.0, 0.0, lift])
    return np.array([point + up, point, end, end + up])


def longest_allowed_push(
    check: Callable[[np.ndarray, np.ndarray, float], None], point: np.ndarray, direction: np.ndarray,
    distance: float, min_fraction: float = 0.5, resolution: float = 0.002,
) -> float:
    """`distance` if `check` allows the push, else the longest one it allows (to `resolution` m)
    if that is at least `min_fraction` of it; otherwise the first refusal is raised.

    mWORD pushes outward from wrinkles near the cloth's edge, and a fixed stretch from there
    often ends beyond the Panda's reach; a shorter push still stretches the wrinkle, where a
    refusal would end the trial. Every distance returned has itself passed `check`.
    """
    try:
        check(point, direction, distance)
        return distance
    except TargetRefused as refusal:
        first_refusal = refusal
    low, high = distance * min_fraction, distance
    try:
        check(point, direction, low)
    except TargetRefused:
        raise first_refusal from None
    while high - low > resolution:
        middle = (low + high) / 2
        try:
            check(point, direction, middle)
            low = middle
        except TargetRefused:
            high = middle
    return low
