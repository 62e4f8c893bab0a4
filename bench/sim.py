"""Simulated-world speed: physics step, one render (colour, depth, with the finger's shadow), the
wrinkle height, one press–drag action, a whole 8-step mWORD trial, one mesh-oracle planning step,
task builds.

Targets (issue 25): task build ≤ 8 s, one press–drag–lift ≤ 1.0 s wall, an oracle plan ≤ 3 s per
step; (issue 13) render ≤ 15 ms per 720² frame, an 8-step trial ≤ 20 s wall, on this machine.
The sim-time / wall-time ratio says how much faster (> 1) or slower
than real time physics runs. The model before issue 13 (main at 24c5a98, same machine):
step 4.3 ms, render 8.7 ms, action 0.80 s, build easy 3.3 s / hard 4.8 s.

Issue 25 throughput (`MUJOCO_GL=egl PYTHONPATH=$PWD python bench/sim.py`, 2 cores shared with
other jobs, so wall times move with the load; the sim time and the physics-step counts do not):

                              main 7905592 (load ~1)    lift/settle/oracle change (load ~3 / ~7)
    press-drag-lift action    1.16 s wall, 0.82 s sim   0.95 / 0.92 s wall, 0.71 s sim
    mesh oracle plan          12.37 s                   2.92 / 2.62 s
    build easy / hard median  4.77 s / 12.17 s          7.03 / 11.33 s (load ~3); 11.8 / 24.9 s (~7)

Physics steps (mj_step calls) for one oracle plan, then the push it chose (dev seeds, before →
after): easy 0 564 → 218 and 102 → 79, easy 1 469 → 195 and 81 → 74, hard 0 714 → 346 and
119 → 132 (a hard flap still sliding settles up to the 0.3 s cap). Where the steps went: a fixed
0.12 s lift spent 11 of its 15 steps with the finger in the air (now it ends once the finger is
clear, the rest is a teleport); the fixed 0.2 s settle ran on cloth already still (now it ends
below an RMS vertex speed of 5 mm/s, at most 0.3 s); the oracle ran 7 whole pushes (now a vertex's
two lengths share the press and their common drag steps, all are screened at the drag's end and
only the best 2 are lifted and settled). The builds were not sped up: a settle-until-still for the
hard build's 5 s rest was measured and not adopted (dev hard seed 3 never stayed under 0.5 mm/s
for 0.1 s in the 5 s; seeds 0 and 1 still had 3–12 mm/s bursts after 1 s).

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

from app.actions import PixelAction, executable_push
from perception import analyze
from perception.height import measure_height
from robot.protocols import TargetRefused
from robot.sim import SimWorld
from robot.sim.camera import SimCamera
from robot.sim.oracle import MeshOracle
from robot.sim.robot import SimRobot
from robot.sim.tasks import build_task
from robot.workspace import Workspace


def timed(function) -> float:
    start = time.perf_counter()
    function()
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--actions", type=int, default=8)
    args = parser.parse_args()

    build_s = timed(lambda: SimWorld())
    world = SimWorld()
    camera = SimCamera(world)
    robot = SimRobot(world, Workspace(world.config.workspace_lower, world.config.workspace_upper))
    config = world.config
    print(
        f"world: {config.grid}x{config.grid} cloth, timestep {config.timestep * 1e3:.0f} ms, "
        f"{config.image_size}^2 camera; model build {build_s * 1e3:.0f} ms"
    )
    for task in ("easy", "hard"):
        builds = [timed(lambda name=task, seed=seed: build_task(world, name, seed)) for seed in range(3)]
        print(
            f"build task {task:4s} (seeds 0-2, uncached): median {statistics.median(builds):.2f} s, "
            f"max {max(builds):.2f} s  target <= 8 s"
        )

    build_task(world, "easy", 0)
    steps = []
    for _ in range(200):
        start = time.perf_counter()
        mujoco.mj_step(world.model, world.data)
        steps.append(time.perf_counter() - start)
    step_ms = statistics.median(steps) * 1e3
    print(
        f"physics step (cloth at rest):     median {step_ms:6.2f} ms  "
        f"-> sim/wall {config.timestep * 1e3 / step_ms:.2f}"
    )

    camera.read()
    renders = []
    for _ in range(30):  # the camera re-renders only after a change, so advance one step first
        world.simulate(config.timestep)
        renders.append(timed(camera.read))
    print(
        f"render 720x720 colour + depth:     median {statistics.median(renders) * 1e3:6.2f} ms  "
        "target <= 15 ms (colour)"
    )
    camera.depth = False
    colour = []
    for _ in range(30):
        world.simulate(config.timestep)
        colour.append(timed(camera.read))
    camera.depth = True
    print(f"render 720x720 colour only:        median {statistics.median(colour) * 1e3:6.2f} ms")
    world.teleport_finger((config.cloth_center[0], config.cloth_center[1], 0.1))
    shadowed = []
    for _ in range(30):
        world.simulate(config.timestep)
        shadowed.append(timed(camera.read))
    world.teleport_finger(config.home)
    print(
        f"render with the finger's shadow:   median {statistics.median(shadowed) * 1e3:6.2f} ms "
        "(colour + depth)"
    )
    frame = camera.read()
    mask = analyze(frame.image).mask
    assert frame.depth_m is not None
    height_s = [
        timed(
            lambda: measure_height(
                frame.depth_m, mask, frame.intrinsics.K, frame.base_T_cam, config.table.cloth_top_z
            )
        )
        for _ in range(20)
    ]
    print(f"wrinkle height from depth:         median {statistics.median(height_s) * 1e3:6.2f} ms")

    start_state = world.get_state()
    walls, sims = [], []
    trial_start = time.perf_counter()
    for step in range(args.actions):
        frame = camera.read()
        result = analyze(frame.image)
        if result.operation_point is None or result.stretch_end is None:
            print(f"  step {step}: mWORD found no wrinkle")
            continue
        try:
            action = PixelAction(result.operation_point, result.stretch_end, "mword")
            report = robot.push(
                executable_push(action, frame, config.table, robot.check_push)
            )  # as the engine
        except TargetRefused as refusal:
            print(f"  step {step}: refused ({refusal})")
            continue
        walls.append(report.duration_s)
        sims.append(report.sim_time_s or 0.0)
    trial_s = time.perf_counter() - trial_start
    wall, sim = statistics.median(walls), statistics.median(sims)
    print(
        f"press-drag-lift action ({len(walls)} runs): median {wall:6.2f} s wall, {sim:.2f} s sim "
        f"-> sim/wall {sim / wall:.2f}  target <= 1.0 s wall"
    )
    print(
        f"whole {args.actions}-step mWORD trial (render, analyze, push): {trial_s:6.2f} s wall  "
        "target <= 20 s"
    )

    world.set_state(start_state)
    oracle = MeshOracle(config)
    plans = [timed(lambda: oracle.plan(world)) for _ in range(2)]
    plan_s = statistics.median(plans)
    print(
        f"mesh oracle plan ({oracle.candidates} candidates, lookahead): median {plan_s:6.2f} s wall per step"
        "  target <= 3 s"
    )
    camera.close()


if __name__ == "__main__":
    main()
