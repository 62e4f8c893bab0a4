"""The mesh oracle: a reference for what pushing can achieve, not a perception method.

It knows the simulated mesh (through the rig's world, the one seam by which a policy may see more
than the camera) and picks, by simulated lookahead, the best of a few candidate pushes toward the
flat shape (`robot.sim.oracle.MeshOracle`). Its push is handed back as pixels on the frame it was
planned on, so it flows through the same geometry, safety checks and session record as mWORD's and
a human's. On hardware there is no mesh: choosing it there is a ConfigError.
"""

from __future__ import annotations

import numpy as np

from perception.errors import ConfigError
from robot.geometry import project_points
from robot.protocols import Frame, TargetRefused

from ..actions import ActionError, PixelAction
from .base import Observation, PolicyContext


class OraclePolicy:
    name = "oracle"
    stochastic = False

    def __init__(self, context: PolicyContext) -> None:
        from robot.sim.oracle import MeshOracle

        if context.rig is None or context.rig.world is None:
            raise ConfigError(
                "the oracle policy knows the simulated mesh: it runs on the simulated world only"
            )
        self.context, self.rig = context, context.rig
        self.world = context.rig.world
        self.planner = MeshOracle(self.world.config)

    def _fit(self, start: np.ndarray, end: np.ndarray, frame: Frame) -> np.ndarray | None:
        """Where the robot would really end this push, or None if the engine would refuse it: the
        engine's own `executable_push` on the push as pixels on `frame` (an operation point off the
        image is refused, and the mesh reaches where the camera does not once the cloth slides to the
        edge of the view; a push beyond the reach is shortened)."""
        try:
            push = self.context.executable(self._action(start, end, frame), frame)
        except (ActionError, TargetRefused):
            return None
        return np.asarray(push.end[:2], float)

    def _action(self, start: np.ndarray, end: np.ndarray, frame: Frame) -> PixelAction:
        """The push as pixels on `frame`, where the engine maps it back onto the cloth top."""
        z = self.rig.table.cloth_top_z
        pixels = project_points(
            frame.intrinsics, frame.base_T_cam, np.array([[start[0], start[1], z], [end[0], end[1], z]])
        )
        return PixelAction(
            (float(pixels[0][0]), float(pixels[0][1])),
            (float(pixels[1][0]), float(pixels[1][1])),
            self.name,
            frame.index,
        )

    def decide(self, observation: Observation) -> PixelAction:
        frame = observation.frame
        try:
            start, end = self.planner.plan(self.world, lambda s, e: self._fit(s, e, frame))
        except TargetRefused as error:
            raise ActionError(str(error)) from None
        return self._action(start, end, frame)


POLICY = OraclePolicy
