"""Assembling a camera + robot (+ task control) for the engine, by backend name."""

from __future__ import annotations

from dataclasses import dataclass

from robot.geometry import TableGeometry
from robot.protocols import Camera, DeviceUnavailable, Robot

from .engine import TaskControl


@dataclass
class Backend:
    name: str
    camera: Camera
    robot: Robot
    table: TableGeometry
    tasks: TaskControl | None = None

    def close(self) -> None:
        self.robot.close()
        self.camera.close()


class SimTasks:
    """TaskControl for the simulated world (cached seeded initial states)."""

    def __init__(self, world) -> None:
        self.world = world

    def load(self, task: str, seed: int) -> None:
        from robot.sim.tasks import load_task

        load_task(self.world, task, seed)


def sim_backend() -> Backend:
    from robot.sim import SimWorld
    from robot.sim.camera import SimCamera
    from robot.sim.robot import SimRobot

    world = SimWorld()
    return Backend("sim", SimCamera(world), SimRobot(world), world.config.table, SimTasks(world))


def choose_backend(
    robot: str = "sim", camera: str = "sim", robot_host: str | None = None, notice=print,
    robot_config: str | None = None, calibration: str | None = None,
) -> Backend:
    """The requested hardware, or the simulated world with one line saying why."""
    if robot == "sim" and camera == "sim":
        return sim_backend()
    try:
        from .hardware import hardware_backend

        return hardware_backend(robot, camera, robot_host, robot_config, calibration)
    except DeviceUnavailable as error:
        notice(f"mword: {error} — falling back to the simulated world")
        return sim_backend()
