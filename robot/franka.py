"""The Franka Emika Panda as a `Robot`, through panda-py.

One push: the shared `PushGuard` checks every commanded finger pose (workspace box, table plane,
IK with the tool pointing down at a yaw that reaches them all); the arm moves above the start
(`move_to_pose`, at that yaw), then press–drag–lift runs under a Cartesian impedance controller
streamed from a planned `motion.CartesianTrajectory` whose contact segment runs `press_depth`
below the cloth (the z stiffness × depth is the press force), and returns to the observation pose.

panda-py's semantics this relies on (src/panda.cpp, 1.x):
- A `PandaContext`'s clock starts in `__enter__`: used without `with`, `ctx.time` counts from the
  clock's epoch and, with `max_runtime > 0`, the first `ok()` is False — the drag never runs. So
  the loop is `with panda.create_context(...) as ctx: while ctx.ok(): ...`.
- `ok()` first re-raises the control thread's pending libfranka error (as RuntimeError);
  `raise_error()` does the same and returns normally when there is none. Either consumes it.
- `move_to_pose` / `move_to_joint_position` return False on failure — after a libfranka error
  (then `raise_error()` raises it) or when the arm settled outside the success threshold (no error).
- libfranka's `Robot.stop()` preempts a running control loop; the loop's error is then pending.
  It can also raise (a lost command) and stop nothing.
The e-stop sets a flag the control loop reads every tick (so the drag ends at the next tick even
when `Robot.stop()` fails) and calls `Robot.stop()`; a motion the e-stop ended — the approach, the
drag or the return home — is reported as stopped (with where the finger is), never as a fault,
and its pending error is consumed so it cannot fail the next push.

Frames (`robot.franka_frames`, the one place that converts): positions are the finger-ball centre
in the base frame, `flange_to_ball` along the flange's z; what libfranka reports and commands is
Desk's end effector (`F_T_EE` on the flange), which the config names and the connect checks
against the robot's state; panda-py's IK solves for the Franka Hand's tool point. The tool points
down (panda-py quaternions are scalar-last).
"""

from __future__ import annotations

import functools
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from perception.errors import ConfigError

from .franka_frames import FRANKA_HAND_F_T_EE, HAND_TCP_OFFSET, ToolFrames, describe, pose_from_column_major
from .geometry import TableGeometry, quaternion_xyzw
from .protocols import DeviceUnavailable, Push, PushReport, RobotFault, TargetRefused
from .workspace import MAX_PRESS_DEPTH, PandaReach, PushGuard, Workspace

SETTLE_S = 0.5  # the control loop runs this long past the trajectory so the impedance settles
CONTACT_TOLERANCE = 1e-4  # m: a streamed target this close to the pressed height is in contact
# The default finger: held in the Franka Hand, its ball centre 0.16 m below the hand's tool point.
FINGER_IN_HAND = HAND_TCP_OFFSET + 0.16


def _default_home() -> tuple[float, ...]:
    from panda_py import constants

    return tuple(float(q) for q in constants.JOINT_POSITION_START)


def _check_range(
    name: str,
    values: float | tuple[float, ...],
    low: float,
    high: float,
    unit: str,
    low_open: bool = False,
    count: int | None = None,
) -> None:
    """ConfigError naming the key and its allowed range if any value is outside it."""
    items = values if isinstance(values, tuple) else (values,)
    if count is not None and len(items) != count:
        raise ConfigError(f"Franka config: {name} needs {count} values, got {len(items)}")
    for value in items:
        below = value <= low if low_open else value < low
        if not np.isfinite(value) or below or value > high:
            bracket, suffix = "(" if low_open else "[", f" {unit}" if unit else ""
            raise ConfigError(
                f"Franka config: {name} {value:g}{suffix} is outside {bracket}{low:g}, {high:g}]{suffix}"
            )


@dataclass(frozen=True)
class FrankaConfig:
    """Everything lab-specific about the arm; loaded from a JSON file (`FrankaConfig.load`).
    Every value is range-checked on construction, so a bad file is one line naming the key."""

    hostname: str = "172.16.0.2"
    workspace_lower: tuple[float, float, float] = (0.25, -0.35, 0.0)
    workspace_upper: tuple[float, float, float] = (0.80, 0.35, 0.45)
    home_joints: tuple[float, ...] = field(default_factory=_default_home)
    # The ball centre's distance from the flange face along the flange's z (measure it: README).
    flange_to_ball: float = FINGER_IN_HAND
    # Desk's end effector on the flange, libfranka's F_T_EE (= F_T_NE · NE_T_EE), 16 numbers
    # column-major as the robot state reports it; checked against the robot at connect.
    F_T_EE: tuple[float, ...] = FRANKA_HAND_F_T_EE
    finger_radius: float = 0.02
    table_z: float = 0.0
    cloth_thickness: float = 0.003
    lift: float = 0.05
    move_speed_factor: float = 0.15
    drag_speed_factor: float = 0.05
    press_depth: float = 0.01
    stiffness_xy: float = 1000.0
    stiffness_z: float = 300.0
    stiffness_rotation: float = 40.0
    control_frequency: float = 1000.0
    torque_thresholds: tuple[float, ...] = (40.0, 40.0, 36.0, 36.0, 32.0, 28.0, 24.0)
    force_thresholds: tuple[float, ...] = (30.0, 30.0, 30.0, 25.0, 25.0, 25.0)
    connect_timeout_s: float = 3.0

    def __post_init__(self) -> None:
        from panda_py import constants

        if not self.hostname.strip():
            raise ConfigError("Franka config: hostname is empty; give the control unit's address")
        Workspace(self.workspace_lower, self.workspace_upper)  # raises ConfigError for a bad box
        _check_range("flange_to_ball", self.flange_to_ball, 0.02, 0.50, "m")
        _check_frame("F_T_EE", self.F_T_EE)
        _check_range("finger_radius", self.finger_radius, 0.002, 0.05, "m")
        _check_range("table_z", self.table_z, -0.30, 0.50, "m")
        _check_range("cloth_thickness", self.cloth_thickness, 0.0, 0.02, "m")
        _check_range("lift", self.lift, 0.01, 0.20, "m")
        _check_range("move_speed_factor", self.move_speed_factor, 0.0, 0.5, "", low_open=True)
        _check_range("drag_speed_factor", self.drag_speed_factor, 0.0, 0.2, "", low_open=True)
        _check_range("press_depth", self.press_depth, 0.0, MAX_PRESS_DEPTH, "m")
        _check_range("stiffness_xy", self.stiffness_xy, 0.0, 3000.0, "N/m", low_open=True)
        _check_range("stiffness_z", self.stiffness_z, 0.0, 3000.0, "N/m", low_open=True)
        _check_range("stiffness_rotation", self.stiffness_rotation, 0.0, 300.0, "Nm/rad", low_open=True)
        _check_range("control_frequency", self.control_frequency, 100.0, 1000.0, "Hz")
        _check_range("torque_thresholds", self.torque_thresholds, 0.0, 100.0, "Nm", low_open=True, count=7)
        _check_range("force_thresholds", self.force_thresholds, 0.0, 100.0, "N", low_open=True, count=6)
        _check_range("connect_timeout_s", self.connect_timeout_s, 0.0, 60.0, "s", low_open=True)
        if len(self.home_joints) != 7:
            raise ConfigError(f"Franka config: home_joints needs 7 joint angles, got {len(self.home_joints)}")
        limits = zip(
            self.home_joints, constants.JOINT_LIMITS_LOWER, constants.JOINT_LIMITS_UPPER, strict=True
        )
        for number, (q, low, high) in enumerate(limits, start=1):
            _check_range(f"home_joints joint {number}", q, float(low), float(high), "rad")
        press_force = self.stiffness_z * self.press_depth
        if press_force >= self.force_thresholds[2]:
            raise ConfigError(
                f"Franka config: the press (stiffness_z × press_depth = {press_force:g} N) reaches the z "
                f"force threshold ({self.force_thresholds[2]:g} N): every push would trigger a reflex; "
                "press less"
            )

    @property
    def workspace(self) -> Workspace:
        return Workspace(self.workspace_lower, self.workspace_upper)

    @property
    def frames(self) -> ToolFrames:
        return ToolFrames(pose_from_column_major(self.F_T_EE), self.flange_to_ball)

    @property
    def table(self) -> TableGeometry:
        return TableGeometry(self.table_z, self.cloth_thickness, self.finger_radius)

    @property
    def impedance(self) -> np.ndarray:
        k, kz, r = self.stiffness_xy, self.stiffness_z, self.stiffness_rotation
        return np.diag([k, k, kz, r, r, r])

    @classmethod
    def load(cls, path: str | Path) -> FrankaConfig:
        import json

        from perception.strict import convert

        path = Path(path)
        if path.is_dir():
            raise ConfigError(f"{path} is a folder; give the Franka config file (JSON)")
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
            raise ConfigError(f"{path}: cannot read the Franka config ({error})") from None
        if isinstance(data, dict) and "finger_length" in data:
            raise ConfigError(
                f"{path}: finger_length is gone (it was measured from panda-py's hand tool point, "
                "whatever Desk's end effector); give flange_to_ball, the ball centre's distance from the "
                "flange face, and F_T_EE, Desk's end effector (README, robot section)"
            )
        return convert(data, cls, source=str(path))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _check_frame(name: str, values: tuple[float, ...]) -> None:
    """ConfigError unless `values` is a rigid transform as libfranka writes one (16, column-major)."""
    if len(values) != 16 or not np.all(np.isfinite(values)):
        raise ConfigError(f"Franka config: {name} needs 16 finite numbers (a 4×4 transform, column-major)")
    pose = pose_from_column_major(values)
    rotation = pose[:3, :3]
    if (
        not np.allclose(pose[3], [0, 0, 0, 1], atol=1e-6)
        or not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-3)
        or np.linalg.det(rotation) < 0
    ):
        raise ConfigError(
            f"Franka config: {name} is not a rigid transform (16 numbers column-major: the rotation's "
            "columns first, then the translation, then 1, as libfranka's RobotState prints it)"
        )


def connect_panda(hostname: str, timeout_s: float, progress: Callable[[str], None]) -> Any:
    """`panda_py.Panda(hostname)`, given up after `timeout_s`: libfranka waits ~60 s in silence
    for an unroutable address or a host that accepts TCP but never answers. The attempt runs in a
    daemon thread (panda-py releases the GIL while connecting); one given up on ends by itself
    when libfranka times out, and a connection it makes then is dropped."""
    try:
        import panda_py
    except ImportError as error:
        raise DeviceUnavailable(f"panda-py cannot load ({error}); install panda-python") from error
    progress(f"connecting to the Franka at {hostname} (waiting up to {timeout_s:g} s)…")
    outcome: dict[str, Any] = {}

    def attempt() -> None:
        try:
            outcome["panda"] = panda_py.Panda(hostname)
        except RuntimeError as error:
            outcome["error"] = error

    thread = threading.Thread(target=attempt, name=f"franka-connect-{hostname}", daemon=True)
    thread.start()
    thread.join(timeout_s)
    if thread.is_alive():
        raise DeviceUnavailable(
            f"no Franka reachable at {hostname}: libfranka got no answer within {timeout_s:g} s; check the "
            "network cable and address, that FCI is enabled in Desk and the brakes are open, or run without "
            "--backend franka"
        )
    if "error" in outcome:
        raise outcome["error"]
    progress(f"connected to the Franka at {hostname}")
    return outcome["panda"]


@dataclass(frozen=True)
class PushPlan:
    """What a push will command: finger-centre targets, Desk's EE path, the joint solutions."""

    push: Push
    targets: np.ndarray  # finger centre: above start, pressed start, pressed end, above end
    joint_solutions: list[np.ndarray]
    orientation_xyzw: np.ndarray  # Desk's EE with the tool down at the yaw the reach check found
    ee_path: np.ndarray  # the EE positions (O_T_EE) that put the ball centre on the targets

    @property
    def approach_ee(self) -> np.ndarray:
        return self.ee_path[0]

    @property
    def q_nullspace(self) -> np.ndarray:
        """The impedance controller's nullspace target: the configuration at the contact start."""
        return self.joint_solutions[1]


class FrankaRobot:
    def __init__(
        self,
        config: FrankaConfig,
        panda_factory: Callable[[str], Any] | None = None,
        progress: Callable[[str], None] | None = None,
        impedance_controller: Callable[..., Any] | None = None,
    ) -> None:
        """`panda_factory(hostname)` gives the `panda_py.Panda` (default: `connect_panda`, which
        says what it is doing through `progress`); `impedance_controller(impedance=...)` makes the
        drag's controller (default `panda_py.controllers.CartesianImpedance`)."""
        self.config = config
        self.frames = config.frames
        self._impedance_controller = impedance_controller
        self.reach = PandaReach(
            finger_length=self.frames.hand_to_ball, q_reference=np.array(config.home_joints)
        )
        self.guard = PushGuard(config.workspace, config.table, self.reach, config.lift, config.press_depth)
        self._stop = threading.Event()
        self._state = "connecting"
        if panda_factory is None:
            panda_factory = functools.partial(
                connect_panda, timeout_s=config.connect_timeout_s, progress=progress or (lambda line: None)
            )
        try:
            self.panda = panda_factory(config.hostname)
        except RuntimeError as error:
            raise DeviceUnavailable(
                f"no Franka reachable at {config.hostname} ({error}); check the network cable, that FCI "
                "is enabled in Desk and the brakes are open, or run without --backend franka"
            ) from error
        self._check_frames()
        robot = self.panda.get_robot()
        robot.set_collision_behavior(
            list(config.torque_thresholds),
            list(config.torque_thresholds),
            list(config.force_thresholds),
            list(config.force_thresholds),
        )
        self._state = "idle"

    def _check_frames(self) -> None:
        """Refuse to start if Desk's end effector is not the one the config names: every pose
        libfranka reports and commands is that frame, so a mismatch puts the finger off by it."""
        robot_F_T_EE = pose_from_column_major(self.panda.get_state().F_T_EE)
        if not self.frames.matches(robot_F_T_EE):
            values = ", ".join(f"{v:.4g}" for v in robot_F_T_EE.ravel(order="F"))
            raise ConfigError(
                f"Franka config: the robot's end-effector frame F_T_EE (Desk's, {describe(robot_F_T_EE)}) "
                f"is not the config's F_T_EE ({describe(self.frames.F_T_EE)}); set Desk's end effector to "
                f"the config's, or F_T_EE in the config to the robot's [{values}] (README, robot section)"
            )

    # --- planning (no motion) --------------------------------------------------------------
    def plan_push(self, push: Push) -> PushPlan:
        if self._stop.is_set():
            raise TargetRefused("the e-stop is engaged: release it before sending a push")
        reach = self.guard.check(push)
        targets = self.guard.targets(push)
        ee = [self.frames.ee_for_hand(self.reach.flange_pose(t, reach.yaw)) for t in targets]
        ee_path = np.array([pose[:3, 3] for pose in ee])
        return PushPlan(push, targets, reach.joint_solutions, quaternion_xyzw(ee[0][:3, :3]), ee_path)

    def check_push(self, push: Push) -> None:
        self.plan_push(push)

    # --- motion ----------------------------------------------------------------------------
    def _fault(self, what: str) -> RobotFault:
        try:
            self.panda.raise_error()
        except RuntimeError as error:
            self._state = f"fault: {error}"
            return RobotFault(
                f"{what} failed: {error}; press 'Recover' (automatic error recovery) to continue"
            )
        self._state = f"fault: {what} did not finish"
        return RobotFault(
            f"{what} did not reach its goal and libfranka reported no error (panda-py stops short when the "
            "arm is blocked or settles outside its success threshold); check the robot and the path, "
            "then recover"
        )

    def _discard_error(self) -> None:
        """Consume the error an e-stop left pending, so it cannot fail the next motion."""
        try:
            self.panda.raise_error()
        except RuntimeError:
            pass

    def _moved(self, what: str, finished: bool) -> bool:
        """True if a motion finished, False if the e-stop ended it; RobotFault otherwise."""
        if finished:
            return True
        if self._stop.is_set():
            self._discard_error()
            return False
        raise self._fault(what)

    def _go_home(self) -> bool:
        return self._moved(
            "moving to the observation pose",
            self.panda.move_to_joint_position(
                [np.array(self.config.home_joints)], speed_factor=self.config.move_speed_factor
            ),
        )

    def home(self) -> None:
        if self._stop.is_set():
            raise TargetRefused("the e-stop is engaged: release it before moving the robot")
        self._go_home()

    def finger_position(self) -> tuple[float, float, float]:
        """Where the finger-ball centre is now (from the robot state)."""
        x, y, z = self.frames.ball_from_ee(np.asarray(self.panda.get_pose(), float))
        return float(x), float(y), float(z)

    def _drag(self, plan: PushPlan) -> tuple[float, float, float] | None:
        """Stream the press–drag–lift to the impedance controller until done or e-stopped.
        Returns where the finger was at the last tick in contact (None if it never got there)."""
        from panda_py import controllers, motion

        trajectory = motion.CartesianTrajectory(
            list(plan.ee_path),
            [plan.orientation_xyzw] * len(plan.ee_path),
            speed_factor=self.config.drag_speed_factor,
        )
        duration = trajectory.get_duration()
        contact_z = plan.ee_path[1][2] + CONTACT_TOLERANCE  # the EE sits a fixed offset above the ball
        controller = (self._impedance_controller or controllers.CartesianImpedance)(
            impedance=self.config.impedance
        )
        contact_end = None
        self.panda.start_controller(controller)
        try:
            with self.panda.create_context(
                frequency=self.config.control_frequency, max_runtime=duration + SETTLE_S
            ) as ctx:
                while ctx.ok() and not self._stop.is_set():
                    t = min(ctx.time, duration)
                    position = trajectory.get_position(t)
                    controller.set_control(position, trajectory.get_orientation(t), plan.q_nullspace)
                    if position[2] <= contact_z:
                        contact_end = self.finger_position()
        except RuntimeError as error:
            if not self._stop.is_set():
                self._state = f"fault: {error}"
                raise RobotFault(f"the control loop stopped: {error}; press 'Recover' to continue") from error
        finally:
            self.panda.stop_controller()
        return contact_end

    def push(self, push: Push) -> PushReport:
        plan = self.plan_push(push)
        started = time.perf_counter()
        self._state = "moving"
        contact_end = None
        approached = not self._stop.is_set() and self._moved(  # an e-stop since the check: no motion
            "moving above the operation point",
            self.panda.move_to_pose(
                [plan.approach_ee],
                [plan.orientation_xyzw],
                speed_factor=self.config.move_speed_factor,
            ),
        )
        if approached and not self._stop.is_set():
            contact_end = self._drag(plan)
        if self._stop.is_set():
            self._discard_error()
            message = "stopped by the e-stop" + (
                "" if contact_end else " before the finger touched the cloth"
            )
            return self._report(plan, self.finger_position(), True, message, started)
        homed = self._go_home()
        if not homed:
            message = "pushed; the e-stop stopped the return to the observation pose"
        elif self._stop.is_set():  # libfranka's stop() failed and the move ran on
            message = "pushed; the e-stop came during the return to the observation pose"
        else:
            message = "pushed"
        stopped = not homed or self._stop.is_set()
        return self._report(plan, contact_end or self.finger_position(), stopped, message, started)

    def _report(
        self, plan: PushPlan, end: tuple[float, float, float], stopped: bool, message: str, started: float
    ) -> PushReport:
        self._state = "stopped (e-stop)" if stopped else "idle"
        return PushReport(
            start=plan.push.point,
            end=end,
            stopped=stopped,
            duration_s=time.perf_counter() - started,
            message=message,
        )

    def stop(self) -> None:
        """E-stop: the control loop exits at its next tick and libfranka stops any motion now."""
        self._stop.set()
        self._state = "stopped (e-stop)"
        try:
            self.panda.get_robot().stop()
        except RuntimeError:
            pass  # nothing was moving, or libfranka could not send it: the control loop reads the flag

    def estopped(self) -> bool:
        return self._stop.is_set()

    def reset_stop(self) -> None:
        self._stop.clear()
        self._discard_error()
        self.recover()

    def recover(self) -> None:
        try:
            self.panda.recover()
        except RuntimeError as error:
            self._state = f"fault: {error}"
            raise RobotFault(
                f"automatic error recovery failed: {error}; use Desk to unlock the robot"
            ) from error
        self._state = "idle"

    def move_to_flange(self, base_T_flange: np.ndarray) -> None:
        """Move the flange to a pose of any orientation (calibration views); refused unless the
        finger stays in the workspace and an in-limit IK solution exists (`PandaReach.solve_flange`)."""
        if self._stop.is_set():
            raise TargetRefused("the e-stop is engaged: release it before moving the robot")
        pose = np.asarray(base_T_flange, float)
        p = pose[:3, 3]
        self.config.workspace.check(self.frames.ball_from_flange(pose), "the finger at a calibration view")
        if self.reach.solve_flange(self.frames.hand_from_flange(pose)) is None:
            raise TargetRefused(
                f"flange pose at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m is out of the Panda's reach "
                "within its joint limits"
            )
        ee = self.frames.ee_from_flange(pose)
        self._moved(
            "moving to a calibration view",
            self.panda.move_to_pose(
                [ee[:3, 3]], [quaternion_xyzw(ee[:3, :3])], speed_factor=self.config.move_speed_factor
            ),
        )

    def base_T_tool(self) -> np.ndarray:
        """The flange pose now (4×4), for the eye-in-hand camera chain: the flange, not Desk's EE,
        so a change of Desk's end-effector setting cannot move the camera."""
        return self.frames.flange_from_ee(np.asarray(self.panda.get_pose(), float))

    def state(self) -> str:
        return self._state

    def close(self) -> None:
        self._state = "disconnected"
