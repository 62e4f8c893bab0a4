"""The simulated Panda: the ball finger as a `Robot`, refusing what the real arm would refuse.

Targets are checked exactly as for the Franka backend — the workspace box, then panda-py's
offline IK for every waypoint with the tool pointing down — before the finger moves. The world
frame is the Panda base frame, so the same numbers mean the same place on both backends.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from ..protocols import PushReport, RobotFault, TargetRefused
from ..workspace import PandaReach, Workspace, push_waypoints
from .world import SimExploded, SimWorld

LIFT = 0.05


class SimRobot:
    def __init__(
        self, world: SimWorld, workspace: Workspace | None = None, reach: PandaReach | None = None,
        drag_speed: float = 0.25,
    ) -> None:
        self.world = world
        self.workspace = workspace or Workspace()
        self.reach = reach or PandaReach()
        self.drag_speed = drag_speed
        self._state = "idle"
        self._busy = threading.Lock()

    def home(self) -> None:
        self.world.teleport_finger(self.world.config.home)

    def check_push(self, point: np.ndarray, direction: np.ndarray, distance: float) -> None:
        if self.world.stop_requested.is_set():
            raise TargetRefused("the e-stop is engaged: release it before sending a push")
        waypoints = push_waypoints(point, direction, distance, LIFT)
        self.workspace.check(waypoints, "push waypoint")
        self.reach.check(waypoints, "push waypoint")

    def push(self, point: np.ndarray, direction: np.ndarray, distance: float) -> PushReport:
        self.check_push(point, direction, distance)
        if not self._busy.acquire(blocking=False):
            raise TargetRefused("the robot is already moving: wait for the current push to finish")
        try:
            waypoints = push_waypoints(point, direction, distance, LIFT)
            self._state = "moving"
            wall, sim = time.perf_counter(), self.world.data.time
            path = self.world.press_drag_lift(waypoints[1][:2], waypoints[2][:2], speed=self.drag_speed)
            self.world.simulate(0.2)
            self.world.check_sane()
            stopped = self.world.stop_requested.is_set()
            self._state = "stopped (e-stop)" if stopped else "idle"
            return PushReport(
                start=tuple(float(x) for x in waypoints[1]),
                end=tuple(float(x) for x in waypoints[2]),
                finger_path=path,
                duration_s=time.perf_counter() - wall,
                sim_time_s=float(self.world.data.time - sim),
                message="stopped by the e-stop mid-drag" if stopped else "pushed",
                stopped=stopped,
            )
        except SimExploded as error:
            self._state = f"fault: {error}"
            raise RobotFault(str(error)) from error
        finally:
            self._busy.release()

    def stop(self) -> None:
        self.world.stop_requested.set()
        self._state = "stopped (e-stop)"

    def reset_stop(self) -> None:
        self.world.stop_requested.clear()
        self._state = "idle"

    def estopped(self) -> bool:
        return self.world.stop_requested.is_set()

    def state(self) -> str:
        return self._state

    def close(self) -> None:
        pass
