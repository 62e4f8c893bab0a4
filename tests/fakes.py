"""The one place for test stand-ins: a faithful `panda_py.Panda` and synthetic chessboard views.

`FakePanda` keeps the semantics of panda-py 1.x (src/panda.cpp) that the Franka backend relies
on, because a stand-in that is kinder than the real thing hides defects (the old recording
stand-in counted a context's time from construction, and a drag that never ran looked fine):
- `create_context` returns a context whose clock starts in `__enter__`; before that its start is
  the clock's epoch, so with `max_runtime > 0` the first `ok()` is False. `ok()` first re-raises a
  pending control-loop error, paces the loop at `frequency` (on a virtual clock, so tests do not
  wait) and counts ticks; `time` is the previous tick's time since `__enter__`.
- `raise_error()` returns normally when nothing is pending and raises (once, consuming it) the
  pending libfranka error when one was injected or caused.
- `move_to_pose` / `move_to_joint_position` / `start_controller` stop the running controller and
  run `recover()` first; the moves return False after a libfranka error (left pending) or when
  told to settle short (no error, as panda-py does outside its success threshold).
- `get_robot().stop()` preempts a running controller or move: its error becomes pending; told to
  (`stop_fails`), it raises a libfranka error and preempts nothing, as when the command is lost.
- `recover()` runs automatic error recovery only when the robot is in error, and can be told to fail.
- Frames as on the arm: the stand-in moves a physical flange with a finger ball `flange_to_ball`
  along its z; `get_pose()` / `get_position()` report Desk's end effector (`O_T_EE` = flange ·
  `F_T_EE`), and `move_to_pose` and the impedance controller's targets are that frame too;
  `get_state()` reports `F_T_EE` (column-major, as panda-py's `RobotState` binding, which has no
  F_T_NE or NE_T_EE) and `O_T_EE`. `panda_py.fk` gives the Franka Hand's tool point.
Every commanded target is recorded in `commands` (the EE position + scalar-last quaternion sent,
and where it puts the ball): each `set_control` of the impedance controller, each `move_to_pose`
waypoint, each joint move (through `panda_py.fk`). While a controller runs, the flange follows
its latest target with a first-order lag and the ball cannot go below `floor_z` (the cloth under
the finger), so "where the finger is" differs from "where it was told to be", as on the arm.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Self

import cv2
import numpy as np
import panda_py
from panda_py import constants, controllers

from robot.calibration import Chessboard
from robot.franka import FINGER_IN_HAND
from robot.franka_frames import F_T_HAND, FRANKA_HAND_F_T_EE, pose_from_column_major
from robot.geometry import CameraIntrinsics, invert_pose, make_pose, quaternion_xyzw

EPOCH_CLOCK_US = (
    1_700_000_000_000_000  # the virtual clock at connection: µs since its epoch, as panda-py counts
)
TRACKING_TAU_S = 0.02  # the flange's lag behind the impedance target
START_POSE = np.asarray(constants.JOINT_POSITION_START, float)  # panda-py's default nullspace target
STOP_MESSAGE = "libfranka: Move command aborted: motion stopped by Robot::stop() (stand-in)"
STOP_FAILED = "libfranka: Stop command rejected: connection lost (stand-in)"


def rotation_from_xyzw(q: np.ndarray) -> np.ndarray:
    x, y, z, w = np.asarray(q, float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


@dataclass(frozen=True)
class Command:
    """One commanded target: `kind` is set_control, move_to_pose or move_to_joint_position;
    `position` and `orientation_xyzw` are Desk's EE as sent, `ball` where that puts the ball."""

    kind: str
    position: np.ndarray
    orientation_xyzw: np.ndarray
    ball: np.ndarray
    tick: int | None = None  # the context tick it was sent in (set_control only)


@dataclass(frozen=True)
class FakeRobotState:
    """The fields of panda-py's `libfranka.RobotState` the backend reads (16 numbers column-major)."""

    O_T_EE: list[float]
    F_T_EE: list[float]
    EE_T_K: list[float]


class FakeContext:
    """panda-py's PandaContext (see the module docstring)."""

    def __init__(self, panda: FakePanda, frequency: float, max_runtime: float, max_iter: int) -> None:
        self._panda, self._dt, self._t_max, self._max_ticks = panda, 1.0 / frequency, max_runtime, max_iter
        self._t_start = 0  # a default-constructed time point: the clock's epoch
        self._t_prev = self._t_start
        self.num_ticks = 0

    def __enter__(self) -> Self:
        self._t_start = self._panda.clock_us
        return self

    def __exit__(self, *exc: object) -> None:
        return None  # exceptions propagate, as from panda-py's __exit__ (False)

    @property
    def time(self) -> float:
        return (self._t_prev - self._t_start) * 1e-6

    def ok(self) -> bool:
        self._panda.tick_hook(self.num_ticks)
        self._panda.raise_pending()
        elapsed = (self._panda.clock_us - self._t_prev) * 1e-6
        if elapsed < self._dt:
            self._panda.advance(self._dt - elapsed)  # the sleep that paces the loop
        self._t_prev = self._panda.clock_us
        self.num_ticks += 1
        self._panda.context_ticks = self.num_ticks
        if self._max_ticks > 0 and self.num_ticks - 1 >= self._max_ticks:
            return False
        return not (self._t_max > 0.0 and self.time >= self._t_max)


class FakeLibfrankaRobot:
    def __init__(self, panda: FakePanda) -> None:
        self._panda = panda

    def set_collision_behavior(self, *thresholds: Any) -> None:
        self._panda.log.append(("set_collision_behavior", thresholds))

    def stop(self) -> None:
        self._panda.log.append(("robot.stop",))
        if self._panda.stop_fails:
            raise RuntimeError(STOP_FAILED)
        self._panda.preempt()


class RecordingImpedance(controllers.CartesianImpedance):
    """The real panda-py controller (so its argument checks apply) that also tells the fake arm."""

    def __init__(self, panda: FakePanda, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._panda = panda
        self.target: tuple[np.ndarray, np.ndarray] | None = None

    def set_control(self, position: Any, orientation: Any, q_nullspace: Any = START_POSE) -> None:
        super().set_control(position, orientation, q_nullspace)
        self.target = (np.array(position, float), np.array(orientation, float))
        self._panda.commands.append(self._panda.command("set_control", *self.target))


class FakePanda:
    """Stands in for `panda_py.Panda` (see the module docstring). Options: `move_to_pose_result`
    and `homing_result` are "ok", "short" (False, no error) or "error" (False, error pending);
    `recovery_fails`; `stop_fails` (libfranka's stop() raises and stops nothing); `F_T_EE` (Desk's
    end effector, column-major) and `flange_to_ball` (the physical finger); `floor_z` (lowest
    ball-centre height the cloth lets the arm reach); `at_tick` {tick: action} run at that tick of
    a control loop and `during_move` {kind: action} while a move runs — e.g. an e-stop from the
    console's thread, or `inject_control_error`."""

    def __init__(
        self,
        hostname: str,
        move_to_pose_result: str = "ok",
        homing_result: str = "ok",
        recovery_fails: bool = False,
        stop_fails: bool = False,
        F_T_EE: tuple[float, ...] = FRANKA_HAND_F_T_EE,
        flange_to_ball: float = FINGER_IN_HAND,
        floor_z: float | None = None,
    ) -> None:
        self.hostname = hostname
        self.move_to_pose_result, self.homing_result = move_to_pose_result, homing_result
        self.recovery_fails, self.stop_fails, self.floor_z = recovery_fails, stop_fails, floor_z
        self.F_T_EE, self.flange_to_ball = pose_from_column_major(F_T_EE), flange_to_ball
        self.at_tick: dict[int, Callable[[], None]] = {}
        self.during_move: dict[str, Callable[[], None]] = {}
        self.log: list[tuple[Any, ...]] = [("connect", hostname)]
        self.commands: list[Command] = []
        self.clock_us = EPOCH_CLOCK_US
        self.context_ticks = 0
        start = panda_py.fk(START_POSE) @ invert_pose(F_T_HAND)
        self.position = start[:3, 3]  # the physical flange
        self.orientation = quaternion_xyzw(start[:3, :3])
        self.controller: RecordingImpedance | None = None
        self.running = False  # the control thread is alive
        self.moving: str | None = None
        self.in_error = False
        self._pending: RuntimeError | None = None
        self._robot = FakeLibfrankaRobot(self)

    @classmethod
    def factory(cls, **options: Any) -> tuple[Callable[[str], FakePanda], dict[str, FakePanda]]:
        """A `panda_factory` for FrankaRobot and the dict that will hold the Panda it made."""
        made: dict[str, FakePanda] = {}

        def make(hostname: str) -> FakePanda:
            made["panda"] = cls(hostname, **options)
            return made["panda"]

        return make, made

    def impedance_controller(self, **kwargs: Any) -> RecordingImpedance:
        return RecordingImpedance(self, **kwargs)

    # --- the robot's side ----------------------------------------------------------------------
    def flange_for(self, position: np.ndarray, orientation_xyzw: np.ndarray) -> np.ndarray:
        """The flange pose that puts Desk's EE at this pose (what the arm does with a target)."""
        return make_pose(rotation_from_xyzw(orientation_xyzw), position) @ invert_pose(self.F_T_EE)

    def ball_of(self, base_T_flange: np.ndarray) -> np.ndarray:
        return base_T_flange[:3, 3] + base_T_flange[:3, 2] * self.flange_to_ball

    def command(self, kind: str, position: np.ndarray, orientation_xyzw: np.ndarray) -> Command:
        ball = self.ball_of(self.flange_for(position, orientation_xyzw))
        tick = self.context_ticks if kind == "set_control" else None
        return Command(kind, np.asarray(position, float), np.asarray(orientation_xyzw, float), ball, tick)

    def ball(self) -> np.ndarray:
        """Where the finger ball is now."""
        return self.ball_of(make_pose(rotation_from_xyzw(self.orientation), self.position))

    def _settle_at(self, base_T_flange: np.ndarray) -> None:
        self.position, self.orientation = base_T_flange[:3, 3].copy(), quaternion_xyzw(base_T_flange[:3, :3])

    def advance(self, seconds: float) -> None:
        """Time passes; a running controller pulls the flange towards its target."""
        self.clock_us += round(seconds * 1e6)
        if self.running and self.controller is not None and self.controller.target is not None:
            goal = self.flange_for(*self.controller.target)
            self.position = self.position + (goal[:3, 3] - self.position) * (
                1 - np.exp(-seconds / TRACKING_TAU_S)
            )
            self.orientation = quaternion_xyzw(goal[:3, :3])
            if self.floor_z is not None:
                self.position[2] += max(0.0, self.floor_z - self.ball()[2])  # the cloth holds the ball up

    def tick_hook(self, tick: int) -> None:
        action = self.at_tick.pop(tick, None)
        if action is not None:
            action()

    def inject_control_error(
        self, message: str = "libfranka: Move command aborted: motion aborted by reflex! [cartesian_reflex]"
    ) -> None:
        """The control thread dies with a libfranka error; it is pending until raised."""
        self._pending = RuntimeError(message)
        self.in_error = True
        self.running = False

    def preempt(self) -> None:
        """libfranka's Robot::stop(): a running control loop or move ends with a pending error."""
        if self.running or self.moving is not None:
            self._pending = RuntimeError(STOP_MESSAGE)
            self.running = False
            self.moving = None

    # --- panda_py.Panda's interface --------------------------------------------------------------
    def get_robot(self) -> FakeLibfrankaRobot:
        return self._robot

    def raise_error(self) -> None:
        self.log.append(("raise_error",))
        self.raise_pending()

    def raise_pending(self) -> None:
        """What both `raise_error()` and `PandaContext.ok()` do: raise the pending error once."""
        error, self._pending = self._pending, None
        if error is not None:
            raise error

    def recover(self) -> None:
        self.log.append(("recover",))
        if self.in_error:
            if self.recovery_fails:
                raise RuntimeError(
                    "libfranka: Automatic error recovery command rejected: command not possible "
                    "in the current mode (User stop pressed?)"
                )
            self.log.append(("automatic_error_recovery",))
            self.in_error = False

    def create_context(self, frequency: float, max_runtime: float = 0.0, max_iter: int = 0) -> FakeContext:
        self.log.append(("create_context", frequency, max_runtime))
        return FakeContext(self, frequency, max_runtime, max_iter)

    def start_controller(self, controller: RecordingImpedance) -> None:
        self.stop_controller()
        self.recover()
        self.log.append(("start_controller", controller))
        self.controller, self.running = controller, True
        self.context_ticks = 0

    def stop_controller(self) -> None:
        if self.controller is not None:
            self.log.append(("stop_controller",))
        self.controller, self.running = None, False

    def _move(self, kind: str, result: str, base_T_flange: np.ndarray) -> bool:
        self.stop_controller()
        self.recover()
        self.moving = kind
        action = self.during_move.pop(kind, None)
        if action is not None:
            action()
        if self.moving is None:  # preempted by Robot::stop()
            return False
        self.moving = None
        self.clock_us += 1_000_000
        if result == "error":
            self._pending = RuntimeError(
                "libfranka: Move command aborted: motion aborted by reflex! [cartesian_reflex]"
            )
            self.in_error = True
            return False
        if result == "short":
            return False
        self._settle_at(base_T_flange)
        return True

    def move_to_pose(
        self,
        positions: list[np.ndarray],
        orientations: list[np.ndarray],
        speed_factor: float = 0.2,
        **kwargs: Any,
    ) -> bool:
        positions = [np.asarray(p, float).reshape(3) for p in positions]
        orientations = [np.asarray(q, float).reshape(4) for q in orientations]
        assert len(positions) == len(orientations) >= 1
        self.log.append(("move_to_pose", np.array(positions), np.array(orientations), speed_factor))
        self.commands += [
            self.command("move_to_pose", p, q) for p, q in zip(positions, orientations, strict=True)
        ]
        return self._move(
            "move_to_pose", self.move_to_pose_result, self.flange_for(positions[-1], orientations[-1])
        )

    def move_to_joint_position(
        self, waypoints: list[np.ndarray], speed_factor: float = 0.2, **kwargs: Any
    ) -> bool:
        waypoints = [np.asarray(q, float).reshape(7) for q in waypoints]
        self.log.append(("move_to_joint_position", np.array(waypoints), speed_factor))
        flanges = [panda_py.fk(q) @ invert_pose(F_T_HAND) for q in waypoints]  # fk: the hand's tool point
        ees = [flange @ self.F_T_EE for flange in flanges]
        self.commands += [
            self.command("move_to_joint_position", T[:3, 3], quaternion_xyzw(T[:3, :3])) for T in ees
        ]
        return self._move("move_to_joint_position", self.homing_result, flanges[-1])

    def get_pose(self) -> np.ndarray:
        """libfranka's O_T_EE: Desk's end effector, not the flange."""
        return make_pose(rotation_from_xyzw(self.orientation), self.position) @ self.F_T_EE

    def get_position(self) -> np.ndarray:
        return self.get_pose()[:3, 3]

    def get_orientation(self) -> np.ndarray:
        return quaternion_xyzw(self.get_pose()[:3, :3])

    def get_state(self) -> FakeRobotState:
        def column_major(pose: np.ndarray) -> list[float]:
            return [float(v) for v in pose.ravel(order="F")]

        return FakeRobotState(
            column_major(self.get_pose()), column_major(self.F_T_EE), column_major(np.eye(4))
        )

    # --- what tests read -------------------------------------------------------------------------
    def names(self) -> list[str]:
        return [entry[0] for entry in self.log]

    def targets(self, kind: str = "set_control") -> list[Command]:
        return [command for command in self.commands if command.kind == kind]


# --- synthetic chessboard views with a known tool_T_cam (hand-eye calibration) -----------------
BOARD = Chessboard(9, 6, 0.025)
INTRINSICS = CameraIntrinsics(960, 720, 900.0, 900.0, 479.5, 359.5)
TRUE_TOOL_T_CAM = make_pose(
    cv2.Rodrigues(np.array([0.03, -0.02, np.pi / 2]))[0], np.array([0.05, -0.03, 0.04])
)
BASE_T_TARGET = make_pose(cv2.Rodrigues(np.array([0.0, 0.0, 0.3]))[0], np.array([0.45, -0.08, 0.0]))
PIXELS_PER_METRE, MARGIN = 4000, 200


def board_texture() -> np.ndarray:
    size = (
        int((BOARD.rows + 1) * BOARD.square * PIXELS_PER_METRE) + 2 * MARGIN,
        int((BOARD.columns + 1) * BOARD.square * PIXELS_PER_METRE) + 2 * MARGIN,
    )
    texture = np.full(size, 255, np.uint8)
    step = BOARD.square * PIXELS_PER_METRE
    for a in range(-1, BOARD.columns):
        for b in range(-1, BOARD.rows):
            if (a + b) % 2 == 0:
                x0, y0 = MARGIN + (a + 1) * step, MARGIN + (b + 1) * step
                texture[int(y0) : int(y0 + step), int(x0) : int(x0 + step)] = 0
    return texture


def render_view(cam_T_target: np.ndarray, texture: np.ndarray) -> np.ndarray:
    """Board plane z = 0 seen through K: pixel ~ K [r1 r2 t] (X, Y, 1)."""
    board_to_image = INTRINSICS.K @ np.column_stack(
        [cam_T_target[:3, 0], cam_T_target[:3, 1], cam_T_target[:3, 3]]
    )
    offset = MARGIN + BOARD.square * PIXELS_PER_METRE  # texture pixel of the first inner corner
    texture_to_board = np.array(
        [
            [1 / PIXELS_PER_METRE, 0, -offset / PIXELS_PER_METRE],
            [0, 1 / PIXELS_PER_METRE, -offset / PIXELS_PER_METRE],
            [0, 0, 1],
        ]
    )
    grey = cv2.warpPerspective(
        texture,
        board_to_image @ texture_to_board,
        (INTRINSICS.width, INTRINSICS.height),
        flags=cv2.INTER_AREA,
        borderValue=180,
    )
    return cv2.cvtColor(cv2.GaussianBlur(grey, (3, 3), 0), cv2.COLOR_GRAY2BGR)


def look_at(eye: np.ndarray, target: np.ndarray, roll: float) -> np.ndarray:
    """base_T_cam (OpenCV camera frame) at `eye` looking at `target`."""
    z = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    rotation = np.column_stack([x, y, z]) @ cv2.Rodrigues(np.array([0, 0, roll]))[0]
    return make_pose(rotation, eye)


def views(count: int, tilt_deg: float, seed: int = 0) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """`count` rendered views of the fixed board and the base_T_tool each was taken at."""
    rng = np.random.default_rng(seed)
    centre = (
        BASE_T_TARGET[:3, :3] @ [BOARD.columns * BOARD.square / 2, BOARD.rows * BOARD.square / 2, 0]
        + BASE_T_TARGET[:3, 3]
    )
    texture = board_texture()
    images, poses = [], []
    for _ in range(count):
        tilt = np.radians(tilt_deg) * rng.uniform(0.5, 1.0)
        azimuth = rng.uniform(0, 2 * np.pi)
        eye = centre + 0.45 * np.array(
            [np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), np.cos(tilt)]
        )
        base_T_cam = look_at(eye, centre, rng.uniform(-0.3, 0.3) * tilt_deg / 25)
        poses.append(base_T_cam @ invert_pose(TRUE_TOOL_T_CAM))
        images.append(render_view(invert_pose(base_T_cam) @ BASE_T_TARGET, texture))
    return images, poses
