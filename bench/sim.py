"""Simulated-world speed: physics step, one press–drag action, one render, task builds.

Targets (issue "simulated world"): one action ≤ 1.5 s wall, one render ≤ 30 ms, on this machine.
The sim-time / wall-time ratio says how much faster (> 1) or slower than real time physics runs.

    python bench/sim.py [--actions 6]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

if not __package__:  # run as a script: keep bench/ from shadowing the project's packages
    sys.path[0] = str(Path(__file__).resolve().parents[1])

from robot.sim.gl import choose_gl_backend

choose_gl_backend()  # before mujoco is imported: it reads MUJOCO_GL once

import mujoco
import numpy as np

from perception import analyze
from robot.geometry import pixels_to_plane
from robot.protocols import Push, TargetRefused
from robot.sim import SimWorld
from robot.sim.camera import SimCamera
from robot.sim.robot import SimRobot
from robot.sim.tasks import build_task


def timed(function) -> float:
    start = time.perf_counter()
    function()
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--actions", type=int, default=6)
    args = parser.parse_args()

    build_s = timed(lambda: SimWorld())
    world = SimWorld()
    camera, robot = SimCamera(world), SimRobot(world)
    config = world.config
    print(f"world: {config.grid}x{config.grid} cloth, timestep {config.timestep * 1e3:.0f} ms, "
          f"{config.image_size}^2 camera; model build {build_s * 1e3:.0f} ms")
    for task in ("easy", "hard"):
        print(f"build task {task:4s} (seed 0, uncached): {timed(lambda: build_task(world, task, 0)):.2f} s")

    build_task(world, "easy", 0)
    steps = []
    for _ in range(200):
        start = time.perf_counter()
        mujoco.mj_step(world.model, world.data)
        steps.append(time.perf_counter() - start)
    step_ms = statistics.median(steps) * 1e3
    print(f"physics step (cloth at rest):     median {step_ms:6.2f} ms  -> sim/wall {config.timestep * 1e3 / step_ms:.2f}")

    camera.read()
    renders = []
    for _ in range(30):  # the camera re-renders only after a change, so advance one step first
        world.simulate(config.timestep)
        renders.append(timed(camera.read))
    print(f"render 720x720 (shadows off):      median {statistics.median(renders) * 1e3:6.2f} ms  target <= 30 ms")

    walls, sims = [], []
    for seed in range(args.actions):
        build_task(world, "easy", seed)
        frame = camera.read()
        result = analyze(frame.image)
        start, end = pixels_to_plane(frame.intrinsics, frame.base_T_cam,
                                     np.array([result.operation_point, result.stretch_end]), config.table.cloth_top_z)
        delta = (end - start)[:2]
        try:
            report = robot.push(Push.of((start[0], start[1], config.table.finger_center_z),
                                        delta / np.linalg.norm(delta), float(np.linalg.norm(delta))))
        except TargetRefused as refusal:
            print(f"  seed {seed}: refused ({refusal})")
            continue
        walls.append(report.duration_s)
        sims.append(report.sim_time_s or 0.0)
    wall, sim = statistics.median(walls), statistics.median(sims)
    print(f"press-drag-lift action ({len(walls)} runs): median {wall:6.2f} s wall, {sim:.2f} s sim "
          f"-> sim/wall {sim / wall:.2f}  target <= 1.5 s wall")
    camera.close()


if __name__ == "__main__":
    main()
