"""Every target is checked here before anything moves: a workspace box, the table plane, then
Panda reachability — one `PushGuard` that the sim and the Franka backends share.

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

from perception.errors import ConfigError

from .geometry import TableGeometry, make_pose
from .protocols import Push, TargetRefused

TOOL_DOWN = np.diag([1.0, -1.0, -1.0])
JOINT_MARGIN = 0.02  # rad kept from every joint limit
# How far the finger ball may ever be commanded into the cloth top (an impedance press pushes the
# target below the surface; the spring's stretch times the z stiffness is the press force).
MAX_PRESS_DEPTH = 0.02
MAX_WORKSPACE_EXTENT = 1.0  # m from the base on any axis; the Panda reaches 0.855 m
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

    def __post_init__(self) -> None:
        lower, upper = np.asarray(self.lower, float), np.asarray(self.upper, float)
        if lower.shape != (3,) or upper.shape != (3,) or not np.all(np.isfinite([lower, upper])):
            raise ConfigError(
                f"the workspace box needs three finite lower and upper bounds (m), got "
                f"{self.lower} and {self.upper}"
            )
        if not np.all(lower < upper):
            raise ConfigError(
                f"the workspace box is empty: lower {self.lower} must be below upper {self.upper} "
                "on every axis"
            )
        if np.any(np.abs(np.concatenate([lower, upper])) > MAX_WORKSPACE_EXTENT):
            raise ConfigError(
                f"the workspace box {self.lower}–{self.upper} reaches beyond "
                f"±{MAX_WORKSPACE_EXTENT} m of the base, farther than the Panda reaches"
            )

    def check(self, points: np.ndarray, what: str) -> None:
        for point in np.atleast_2d(points):
            outside = [
                axis
                for axis, (v, lo, hi) in enumerate(zip(point, self.lower, self.upper, strict=True))
                if not lo <= v <= hi
            ]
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
    """Offline IK for the finger centre. panda-py's IK solves for the Franka Hand's tool point
    (`robot.franka_frames`), which sits `finger_length` straight above the ball centre; the
    poses named "flange" here are that frame."""

    finger_length: float = 0.16
    q_reference: np.ndarray = field(default_factory=_default_reference)
    yaws: tuple[float, ...] = TOOL_YAWS

    def flange_pose(self, finger_center: np.ndarray, yaw: float = 0.0) -> np.ndarray:
        return make_pose(tool_down(yaw), np.asarray(finger_center, float) + [0.0, 0.0, self.finger_length])

    def solve_flange(self, base_T_flange: np.ndarray, q_near: np.ndarray | None = None) -> np.ndarray | None:
        """The in-limit joint solution for a flange pose of any orientation nearest `q_near`
        (default: the reference pose), or None if there is none."""
        import panda_py
        from panda_py import constants

        q_near = self.q_reference if q_near is None else np.asarray(q_near, float)
        solutions = panda_py.ik_full(np.asarray(base_T_flange, float), q_near, float(q_near[6]))
        lower = np.asarray(constants.JOINT_LIMITS_LOWER) + JOINT_MARGIN
        upper = np.asarray(constants.JOINT_LIMITS_UPPER) - JOINT_MARGIN
        valid = [q for q in solutions if np.all(np.isfinite(q)) and np.all(q >= lower) and np.all(q <= upper)]
        if not valid:
            return None
        return min(valid, key=lambda q: float(np.linalg.norm(q - q_near)))

    def solve(
        self, finger_center: np.ndarray, q_near: np.ndarray | None = None, yaw: float = 0.0
    ) -> np.ndarray | None:
        """Joint solution with the tool down at `yaw` nearest `q_near`, or None if unreachable."""
        return self.solve_flange(self.flange_pose(finger_center, yaw), q_near)

    def _chain(self, points: np.ndarray, yaw: float) -> list[np.ndarray] | None:
        """Solutions for each point in turn, each seeded from the last, so they lie on one branch."""
        solutions, q_near = [], self.q_reference
        for point in points:
            q = self.solve(point, q_near, yaw)
            if q is None:
                return None
            solutions.append(q)
            q_near = q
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
                    f"{what} at ({point[0]:.3f}, {point[1]:.3f}, {point[2]:.3f}) m is out of the Panda's "
                    "reach with the tool pointing down; choose a point nearer the middle of the workspace"
                )
        raise TargetRefused(f"no single tool yaw reaches all {len(points)} {what}s; make the motion shorter")


@dataclass(frozen=True)
class PushGuard:
    """The one check every push passes before it moves, on every backend: each finger-centre pose
    the robot will be commanded to — above the start, the pressed contact path (`press_depth`
    below resting on the cloth), above the end — inside the workspace box, never more than
    `MAX_PRESS_DEPTH` into the cloth top, and reachable by the Panda at one tool yaw.

    The motions between these poses are straight lines (panda-py's time-optimal Cartesian
    trajectories through them) and the box and the half-space above the floor are convex, so
    every pose in between passes too.
    """

    workspace: Workspace
    table: TableGeometry
    reach: PandaReach
    lift: float
    press_depth: float = 0.0

    def targets(self, push: Push) -> np.ndarray:
        """Finger-centre targets (4, 3): above start, pressed start, pressed end, above end."""
        targets = push.waypoints(self.lift)
        targets[1:3, 2] -= self.press_depth
        return targets

    @property
    def floor_z(self) -> float:
        """The lowest finger-centre height ever commanded."""
        return self.table.finger_center_z - MAX_PRESS_DEPTH

    def check(self, push: Push) -> ReachPlan:
        targets = self.targets(push)
        for target in targets:
            if target[2] < self.floor_z - 1e-9:
                raise TargetRefused(
                    f"push target at ({target[0]:.3f}, {target[1]:.3f}, {target[2]:.3f}) m is below the "
                    f"table: the finger centre may go down to z = {self.floor_z:.3f} m (resting on the "
                    f"cloth at {self.table.finger_center_z:.3f} m, pressed at most {MAX_PRESS_DEPTH} m)"
                )
        self.workspace.check(targets, "push target")
        return self.reach.check(targets, "push target")


def longest_allowed_push(
    check: Callable[[Push], object], push: Push, min_fraction: float = 0.5, resolution: float = 0.002
) -> Push:
    """`push` if `check` allows it, else the same push shortened to the longest length it allows
    (to `resolution` m) if that is at least `min_fraction` of it; otherwise the first refusal is raised.

    mWORD pushes outward from wrinkles near the cloth's edge, and a fixed stretch from there
    often ends beyond the Panda's reach; a shorter push still stretches the wrinkle, where a
    refusal would end the trial. Every push returned has itself passed `check`.
    """
    try:
        check(push)
        return push
    except TargetRefused as refusal:
        first_refusal = refusal
    low, high = push.distance * min_fraction, push.distance
    try:
        check(push.shortened(low))
    except TargetRefused:
        raise first_refusal from None
    while high - low > resolution:
        middle = (low + high) / 2
        try:
            check(push.shortened(middle))
            low = middle
        except TargetRefused:
            high = middle
    return push.shortened(low)
