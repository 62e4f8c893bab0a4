"""A rig: the camera, robot and table geometry a trial runs on, plus task control in sim.

Each backend has one factory next to it (`robot.sim.rig`, `robot.franka_rig`, `robot.recorded`);
`open_rig` is the one place that chooses among them and falls back to the simulated world, with one
line saying why, when the requested hardware is absent. A rig is a context manager, so every caller
closes the devices it opened in one way.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType
from typing import TYPE_CHECKING, Protocol

from .geometry import TableGeometry
from .protocols import Camera, DeviceUnavailable, Robot

if TYPE_CHECKING:
    from .sim.world import SimWorld


class TaskControl(Protocol):
    """What a simulated world adds: putting the cloth into a task's initial state."""

    def load(self, task: str, seed: int) -> None: ...


@dataclass
class Rig:
    name: str  # "sim", "franka" or "recorded"
    camera: Camera
    robot: Robot
    table: TableGeometry
    tasks: TaskControl | None = None
    # The simulated world itself, for policies allowed to see the mesh (the oracle); None on hardware.
    world: SimWorld | None = None

    def close(self) -> None:
        try:
            self.robot.close()
        finally:
            self.camera.close()

    def __enter__(self) -> Rig:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, traceback: TracebackType | None
    ) -> None:
        self.close()


@dataclass(frozen=True)
class RigRequest:
    """What the operator asked for on the command line."""

    robot: str = "sim"  # "sim" or "franka"
    camera: str = "sim"  # "sim", "realsense", or a folder / recording to play
    robot_host: str | None = None
    robot_config: str | None = None
    calibration: str | None = None


def open_rig(request: RigRequest = RigRequest(), notice: Callable[[str], None] = print) -> Rig:
    """The requested hardware, or the simulated world with one line saying why it is not there."""
    from .sim.rig import open_sim_rig

    if request.robot == "sim" and request.camera == "sim":
        return open_sim_rig()
    try:
        if request.robot == "franka":
            from .franka_rig import open_franka_rig

            return open_franka_rig(request, notice)
        from .recorded import open_recorded_rig

        return open_recorded_rig(request.camera)
    except DeviceUnavailable as error:
        notice(f"mword: {error} — falling back to the simulated world")
        return open_sim_rig()
