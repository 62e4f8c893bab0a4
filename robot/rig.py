"""A rig: the camera, robot and table geometry a trial runs on, plus task control in sim.

Each backend has one factory next to it (`robot.sim.rig`, `robot.franka_rig`, `robot.recorded`),
and `robot.backends.open_rig` chooses among them: the type imports none of its factories, so the
factories can import it (docs/ARCHITECTURE.md, "Layers"). A rig is a context manager, so every
caller closes the devices it opened in one way.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import TracebackType
from typing import TYPE_CHECKING, Protocol

from .geometry import TableGeometry
from .progress import Progress
from .protocols import Camera, Robot

if TYPE_CHECKING:
    from .sim.world import SimWorld


class TaskControl(Protocol):
    """What a simulated world adds: putting the cloth into a task's initial state (`progress`
    hears each step of a build that is not cached)."""

    def load(self, task: str, seed: int, progress: Progress | None = None) -> None: ...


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
