"""An e-stop pressed at a known physics step of the simulated world, for the e-stop tests."""

from __future__ import annotations

import mujoco
import numpy as np

from robot.protocols import Robot
from robot.sim import SimWorld


class EStopAt:
    """Presses the e-stop from inside MuJoCo's step (its control callback, `mjcb_control`) the
    first time the finger centre is `distance` m along the drag from `start`: the e-stop lands at
    a known physics step, however fast or loaded the machine is — no timer races the push."""

    def __init__(
        self, world: SimWorld, robot: Robot, start: np.ndarray, direction: np.ndarray, distance: float
    ) -> None:
        self.robot, self.distance = robot, distance
        self.start, self.direction = np.asarray(start, float), np.asarray(direction, float)
        first = world.model.joint("finger_x").qposadr[0]
        self._finger = slice(first, first + 3)  # the finger's x, y, z in qpos
        self.time: float | None = None  # sim time of the step the e-stop came in
        self.finger: np.ndarray | None = None

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        finger = data.qpos[self._finger]
        if self.time is None and (finger[:2] - self.start) @ self.direction >= self.distance:
            self.time, self.finger = float(data.time), finger.copy()
            self.robot.stop()

    def __enter__(self) -> EStopAt:
        mujoco.set_mjcb_control(self)
        return self

    def __exit__(self, *exc: object) -> None:
        mujoco.set_mjcb_control(None)
