"""Hardware backends for the console: Franka + RealSense (or a recorded camera).

Filled in by the hardware issue; until a backend module is present the request is reported as
unavailable and the console falls back to the simulated world.
"""

from __future__ import annotations

from robot.protocols import DeviceUnavailable

from .backends import Backend


def hardware_backend(robot: str, camera: str, robot_host: str | None) -> Backend:
    raise DeviceUnavailable(f"the {robot} robot / {camera} camera backends are not part of this build yet")
