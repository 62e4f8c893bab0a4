"""A task's seeded lighting belongs to the task: a state loaded from the cache looks exactly like
the same task built afresh, in this process and in another one (the bench's arms load states
other processes built, and a pair compares arms that must have seen the same scene)."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from robot.sim import SimWorld
from robot.sim.camera import SimCamera
from robot.sim.tasks import cache_path, load_task

ROOT = Path(__file__).resolve().parents[1]
TASK, SEED = "flat", 17  # builds in a moment; every task is lit by its seed the same way

RENDER_IN_ANOTHER_PROCESS = """
import sys
import numpy as np
from robot.sim import SimWorld
from robot.sim.camera import SimCamera
from robot.sim.tasks import load_task
world = SimWorld()
camera = SimCamera(world)
print("cached" if load_task(world, sys.argv[1], int(sys.argv[2])) else "built")
np.save(sys.argv[3], camera.read().image)
camera.close()
"""


def render(world: SimWorld) -> np.ndarray:
    camera = SimCamera(world)
    try:
        return camera.read().image
    finally:
        camera.close()


def test_a_cached_task_renders_exactly_as_a_fresh_build_here_and_in_another_process(tmp_path):
    builder = SimWorld()
    cache_path(builder, TASK, SEED).unlink(missing_ok=True)
    assert load_task(builder, TASK, SEED) is False  # built, and cached
    built = render(builder)

    loader = SimWorld()
    unlit = render(loader)  # the same flat cloth under the model's default light
    assert load_task(loader, TASK, SEED) is True
    assert np.array_equal(render(loader), built)
    assert not np.array_equal(unlit, built)  # the seed's light shows: the comparison can fail

    image = tmp_path / "image.npy"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}  # MWORD_CACHE: this run's cache (conftest)
    run = subprocess.run(
        [sys.executable, "-c", RENDER_IN_ANOTHER_PROCESS, TASK, str(SEED), str(image)],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        timeout=120,
    )
    assert run.returncode == 0 and run.stdout.strip() == "cached", run.stderr[-2000:]
    assert np.array_equal(np.load(image), built)
