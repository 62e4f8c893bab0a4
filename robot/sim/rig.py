"""The simulated rig: one MuJoCo world seen by its top-down camera and pushed by its ball finger."""

from __future__ import annotations

from ..progress import Progress
from ..rig import Rig
from .camera import SimCamera
from .model import SimConfig
from .robot import SimRobot
from .tasks import TaskName, load_task
from .world import SimWorld


class SimTasks:
    """Task control for the simulated world: seeded initial states, cached on disk."""

    def __init__(self, world: SimWorld) -> None:
        self.world = world

    def load(self, task: str, seed: int, progress: Progress | None = None) -> None:
        load_task(self.world, task, seed, progress=progress)  # type: ignore[arg-type]  # load_task names an unknown task


def open_sim_rig(config: SimConfig = SimConfig()) -> Rig:
    world = SimWorld(config)
    return Rig("sim", SimCamera(world), SimRobot(world), config.table, SimTasks(world), world)


__all__ = ["SimTasks", "TaskName", "open_sim_rig"]
