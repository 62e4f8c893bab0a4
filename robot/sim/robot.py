"""The simulated Panda: the ball finger as a `Robot`, refusing what the real arm would refuse.

Targets are checked by the same `PushGuard` as on the Franka backend — the workspace box, the
table plane, then panda-py's offline IK with the tool pointing down — before the finger moves.
The world frame is the Panda base frame, so the same numbers mean the same place on both
backends. The sim presses with a capped force rather than a depth, so its guard has no press depth.
The e-stop ends the press–drag within one physics step (`SimWorld.simulate`'s `until`); the
finger then lifts where it stopped, and the report says so and where.
"""

from __future__ import annotations

import time

import numpy as np

from ..protocols import Push, PushReport, RobotFault, TargetRefused
from ..workspace import PandaReach, PushGuard, Workspace
from .world import SimExploded, SimWorld

LIFT = 0.05
# s the cloth rests at most after a push before the camera sees it: it rests until it is still
# (`SimWorld.settle`), on easy pushes 0–24 steps; the cap keeps the old worst case, a fixed 0.12 s
# lift then 0.2 s of rest, now that the lift ends once the finger is clear of the cloth.
SETTLE_S = 0.3


class SimRobot:
    def __init__(
        self,
        world: SimWorld,
        workspace: Workspace | None = None,
        reach: PandaReach | None = None,
        drag_speed: float = 0.25,
    ) -> None:
        self.world = world
        box = workspace or Workspace(world.config.workspace_lower, world.config.workspace_upper)
        self.guard = PushGuard(box, world.config.table, reach or PandaReach(), LIFT)
        self.drag_speed = drag_speed
        self._state = "idle"

    def home(self) -> None:
        self.world.teleport_finger(self.world.config.home)

    def check_push(self, push: Push) -> None:
        if self.estopped():
            raise TargetRefused("the e-stop is engaged: release it before sending a push")
        self.guard.check(push)

    def push(self, push: Push) -> PushReport:
        self.check_push(push)
        try:
            if self.estopped():  # the e-stop came after the check: nothing moves
                self._state = "stopped (e-stop)"
                x, y, z = self.world.finger_position()
                return PushReport(
                    push.point,
                    (float(x), float(y), float(z)),
                    stopped=True,
                    message="stopped by the e-stop before the finger touched the cloth",
                )
            self._state = "moving"
            wall, sim = time.perf_counter(), self.world.data.time
            path = self.world.press_drag_lift(
                np.array(push.point[:2]), np.array(push.end[:2]), speed=self.drag_speed
            )
            stopped = self.estopped()
            if not stopped:  # after an e-stop the push ends once the finger is up: no settling
                self.world.settle(SETTLE_S)
            self.world.check_sane()
            self._state = "stopped (e-stop)" if stopped else "idle"
            end = path[-1]  # where the drag ended: where the e-stop caught the finger, if it did
            return PushReport(
                start=push.point,
                end=end,
                stopped=stopped,
                duration_s=time.perf_counter() - wall,
                sim_time_s=float(self.world.data.time - sim),
                message=f"stopped by the e-stop mid-drag at ({end[0]:.3f}, {end[1]:.3f}) m"
                if stopped
                else "pushed",
            )
        except SimExploded as error:
            self._state = f"fault: {error}"
            raise RobotFault(str(error)) from error

    def stop(self) -> None:
        self.world.stop_requested.set()
        self._state = "stopped (e-stop)"

    def estopped(self) -> bool:
        return self.world.stop_requested.is_set()

    def reset_stop(self) -> None:
        self.world.stop_requested.clear()
        self._state = "idle"

    def state(self) -> str:
        return self._state

    def close(self) -> None:
        pass
