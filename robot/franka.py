"""The Franka Emika Panda as a `Robot`, through panda-py.

One push: check every waypoint (workspace box, then IK with the tool pointing down at a yaw that
reaches them all), move above the start (`move_to_pose`, at that yaw), then press–drag–lift
under a Cartesian impedance controller that follows a planned `motion.CartesianTrajectory` whose
contact segment runs `press_depth` below the cloth (the z stiffness × depth is the press force),
and return to the observation pose. Every `move_to_*` that returns False is followed by
`raise_error()`, control-loop errors surface from `ctx.ok()`, and both become `RobotFault`;
`recover()` runs libfranka's automatic error recovery.
The e-stop stops the controller and libfranka's running motion at once.

Frames: positions are the finger-ball centre in the base frame; the flange sits `finger_length`
above it (tool pointing down: quaternion xyzw [1, 0, 0, 0] at yaw 0 — panda-py is scalar-last).
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .geometry import quaternion_xyzw
from .protocols import DeviceUnavailable, PushReport, RobotFault, TargetRefused
from .workspace import PandaReach, Workspace, push_waypoints


def _default_home() -> tuple[float, ...]:
    from panda_py import constants

    return tuple(float(q) for q in constants.JOINT_POSITION_START)


@dataclass(frozen=True)
class FrankaConfig:
    """Everything lab-specific about the arm; loaded from a JSON file (`FrankaConfig.load`)."""

    hostname: str = "172.16.0.2"
    workspace_lower: tuple[float, float, float] = (0.25, -0.35, 0.0)
    workspace_upper: tuple[float, float, float] = (0.80, 0.35, 0.45)
    home_joints: tuple[float, ...] = field(default_factory=_default_home)
    finger_length: float = 0.16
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

    @property
    def workspace(self) -> Workspace:
        return Workspace(self.workspace_lower, self.workspace_upper)

    @property
    def impedance(self) -> np.ndarray:
        k, kz, r = self.stiffness_xy, self.stiffness_z, self.stiffness_rotation
        return np.diag([k, k, kz, r, r, r])

    @classmethod
    def load(cls, path: str | Path) -> FrankaConfig:
        path = Path(path)
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as error:
            raise ValueError(f"{path}: cannot read the Franka config ({error})") from None
        known = set(cls.__dataclass_fields__)
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"{path}: unknown Franka config keys {sorted(unknown)}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class PushPlan:
    """What a push will send: the approach pose and the impedance-controlled path (flange)."""

    waypoints: np.ndarray  # finger-centre: above start, start, end, above end
    joint_solutions: list[np.ndarray]
    orientation_xyzw: np.ndarray  # tool down at the yaw the reach check found
    approach_flange: np.ndarray
    contact_path: list[np.ndarray]  # flange positions: above start, pressed start, pressed end, above end


class FrankaRobot:
    def __init__(self, config: FrankaConfig, panda_factory: Callable[[str], Any] | None = None) -> None:
        self.config = config
        self.reach = PandaReach(finger_length=config.finger_length, q_reference=np.array(config.home_joints))
        self._stop = threading.Event()
        self._busy = threading.Lock()
        self._state = "connecting"
        if panda_factory is None:
            import panda_py

            panda_factory = panda_py.Panda
        try:
            self.panda = panda_factory(config.hostname)
        except RuntimeError as error:
            raise DeviceUnavailable(
                f"no Franka reachable at {config.hostname} ({error}); check the network cable, that FCI "
                "is enabled in Desk and the brakes are open, or run without --backend franka"
            ) from error
        robot = self.panda.get_robot()
        robot.set_collision_behavior(
            list(config.torque_thresholds), list(config.torque_thresholds),
            list(config.force_thresholds), list(config.force_thresholds),
        )
        self._state = "idle"

    # --- planning (no motion) --------------------------------------------------------------
    def plan_push(self, point: np.ndarray, direction: np.ndarray, distance: float) -> PushPlan:
        if self._stop.is_set():
            raise TargetRefused("the e-stop is engaged: release it before sending a push")
        waypoints = push_waypoints(point, direction, distance, self.config.lift)
        self.config.workspace.check(waypoints, "push waypoint")
        reach = self.reach.check(waypoints, "push waypoint")
        up = np.array([0.0, 0.0, self.config.finger_length])
        press = np.array([0.0, 0.0, self.config.press_depth])
        contact = [waypoints[0] + up, waypoints[1] + up - press, waypoints[2] + up - press, waypoints[3] + up]
        return PushPlan(waypoints, reach.joint_solutions, quaternion_xyzw(reach.rotation), waypoints[0] + up, contact)

    def check_push(self, point: np.ndarray, direction: np.ndarray, distance: float) -> None:
        self.plan_push(point, direction, distance)

    # --- motion ----------------------------------------------------------------------------
    def _fault(self, what: str) -> RobotFault:
        try:
            self.panda.raise_error()
        except RuntimeError as error:
            self._state = f"fault: {error}"
            return RobotFault(f"{what} failed: {error}; press 'Recover' (automatic error recovery) to continue")
        self._state = f"fault: {what} failed"
        return RobotFault(f"{what} failed without an error from libfranka; check the robot, then recover")

    def home(self) -> None:
        if not self.panda.move_to_joint_position([np.array(self.config.home_joints)],
                                                 speed_factor=self.config.move_speed_factor):
            raise self._fault("moving to the observation pose")

    def push(self, point: np.ndarray, direction: np.ndarray, distance: float) -> PushReport:
        from panda_py import controllers, motion

        plan = self.plan_push(point, direction, distance)
        if not self._busy.acquire(blocking=False):
            raise TargetRefused("the robot is already moving: wait for the current push to finish")
        started = time.perf_counter()
        path: list[tuple[float, float, float]] = []
        try:
            self._state = "moving"
            if not self.panda.move_to_pose([plan.approach_flange], [plan.orientation_xyzw],
                                           speed_factor=self.config.move_speed_factor):
                raise self._fault("moving above the operation point")
            trajectory = motion.CartesianTrajectory(
                plan.contact_path, [plan.orientation_xyzw] * len(plan.contact_path),
                speed_factor=self.config.drag_speed_factor)
            controller = controllers.CartesianImpedance(impedance=self.config.impedance)
            self.panda.start_controller(controller)
            try:
                context = self.panda.create_context(frequency=self.config.control_frequency,
                                                    max_runtime=trajectory.get_duration() + 0.5)
                while context.ok():
                    if self._stop.is_set():
                        break
                    t = min(context.time, trajectory.get_duration())
                    controller.set_control(trajectory.get_position(t), trajectory.get_orientation(t))
                    if context.num_ticks % 50 == 0:
                        flange = np.asarray(self.panda.get_position(), float)
                        path.append(tuple(float(x) for x in flange - [0.0, 0.0, self.config.finger_length]))
            except RuntimeError as error:
                self._state = f"fault: {error}"
                raise RobotFault(f"the control loop stopped: {error}; press 'Recover' to continue") from error
            finally:
                self.panda.stop_controller()
            stopped = self._stop.is_set()
            if not stopped:
                self.home()
            self._state = "stopped (e-stop)" if stopped else "idle"
            return PushReport(
                start=tuple(float(x) for x in plan.waypoints[1]), end=tuple(float(x) for x in plan.waypoints[2]),
                finger_path=path, duration_s=time.perf_counter() - started,
                message="stopped by the e-stop" if stopped else "pushed",
                stopped=stopped,
            )
        finally:
            self._busy.release()

    def stop(self) -> None:
        """E-stop: the control loop exits at its next tick and libfranka stops any motion now."""
        self._stop.set()
        self._state = "stopped (e-stop)"
        try:
            self.panda.get_robot().stop()
        except RuntimeError:
            pass  # nothing was moving

    def reset_stop(self) -> None:
        self._stop.clear()
        self.recover()

    def estopped(self) -> bool:
        return self._stop.is_set()

    def recover(self) -> None:
        try:
            self.panda.recover()
        except RuntimeError as error:
            self._state = f"fault: {error}"
            raise RobotFault(f"automatic error recovery failed: {error}; use Desk to unlock the robot") from error
        self._state = "idle"

    def move_to_flange(self, base_T_flange: np.ndarray) -> None:
        """Move the flange to a pose (calibration views); refused if no in-limit IK solution."""
        import panda_py

        solutions = panda_py.ik_full(base_T_flange, np.array(self.config.home_joints), self.config.home_joints[6])
        if not any(np.all(np.isfinite(q)) for q in solutions):
            p = base_T_flange[:3, 3]
            raise TargetRefused(f"flange pose at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m is out of the Panda's reach")
        if not self.panda.move_to_pose([base_T_flange[:3, 3]], [quaternion_xyzw(base_T_flange[:3, :3])],
                                       speed_factor=self.config.move_speed_factor):
            raise self._fault("moving to a calibration view")

    def base_T_tool(self) -> np.ndarray:
        """The flange pose now (4×4), for the eye-in-hand camera chain."""
        return np.asarray(self.panda.get_pose(), float)

    def state(self) -> str:
        return self._state

    def close(self) -> None:
        self._state = "disconnected"
