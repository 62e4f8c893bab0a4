"""Seeded initial states for the thesis's two tasks, built once and cached on disk.

- flat: the cloth as built, settled — the reference the thesis measures before making wrinkles.
- easy: 3–5 seeded inward pushes from the edges, then a 1 s settle: wrinkles that 2D pushes can
  remove.
- hard: one seeded corner folded over first (grasped by a temporary weld, laid over along an arc,
  released), then the easy crumpling.

A built state is the MuJoCo integration state (positions, velocities and the flex plasticity),
saved under `$MWORD_CACHE` (default `~/.cache/mword-console/sim`) in a file keyed by the task,
seed, builder version and a hash of the world's MJCF, so any change to the world rebuilds.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from perception.errors import ConfigError

from .model import build_xml
from .world import SimWorld

TaskName = Literal["flat", "easy", "hard"]
TASKS: tuple[TaskName, ...] = ("flat", "easy", "hard")
BUILDER_VERSION = 1


@dataclass(frozen=True)
class Push:
    start: tuple[float, float]
    end: tuple[float, float]


def edge_vertices(grid: int) -> np.ndarray:
    """Flex indices of the grid's outline (vertex ix·n + iy), corners included."""
    ix, iy = np.divmod(np.arange(grid * grid), grid)
    return np.flatnonzero((ix == 0) | (iy == 0) | (ix == grid - 1) | (iy == grid - 1))


def crumple(world: SimWorld, rng: np.random.Generator) -> list[Push]:
    """3–5 inward pushes, each planned on the cloth as it lies after the previous ones: start
    3–5 cm inside a random outline vertex, head for the cloth’s centroid ± 25°, 4–8 cm long."""
    outline = edge_vertices(world.config.grid)
    pushes = []
    for _ in range(int(rng.integers(3, 6))):
        vertices = world.cloth_vertices()[:, :2]
        edge = vertices[int(rng.choice(outline))]
        inward = vertices.mean(axis=0) - edge
        inward /= np.linalg.norm(inward)
        angle = float(rng.uniform(-0.45, 0.45))
        rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        start = edge + inward * float(rng.uniform(0.03, 0.05))
        end = start + rotation @ inward * float(rng.uniform(0.04, 0.08))
        push = Push(tuple(start), tuple(end))
        world.press_drag_lift(np.array(push.start), np.array(push.end))
        pushes.append(push)
    return pushes


def build_task(world: SimWorld, task: TaskName, seed: int) -> None:
    """Put `world` into the task's initial state, simulating it from the flat cloth."""
    if task not in TASKS:
        raise ConfigError(f"unknown task {task!r}: choose one of {', '.join(TASKS)}")
    world.reset_flat()
    if task == "flat":
        return
    rng = np.random.default_rng([seed, TASKS.index(task)])
    if task == "hard":
        corner = int(rng.integers(4))
        corner_xy = np.array(world.config.rest_position(world.config.corner_vertices[corner])[:2])
        center = np.array(world.config.cloth_center)
        landing = corner_xy + (center - corner_xy) * float(rng.uniform(1.0, 1.2))
        world.fold_corner(corner, landing)
    crumple(world, rng)
    world.simulate(1.0)
    world.check_sane()


def cache_dir() -> Path:
    return Path(os.environ.get("MWORD_CACHE", Path.home() / ".cache" / "mword-console" / "sim"))


def cache_path(world: SimWorld, task: TaskName, seed: int) -> Path:
    key = hashlib.sha1(f"{BUILDER_VERSION}|{build_xml(world.config)}".encode()).hexdigest()[:12]
    return cache_dir() / f"{task}-seed{seed}-{key}.npy"


def load_task(world: SimWorld, task: TaskName, seed: int, use_cache: bool = True) -> bool:
    """Restore the task's initial state, building (and caching) it if needed. True if cached."""
    path = cache_path(world, task, seed)
    if use_cache and path.is_file():
        try:
            world.set_state(np.load(path))
            return True
        except (ValueError, OSError):
            path.unlink(missing_ok=True)  # a stale or truncated cache file: rebuild it
    build_task(world, task, seed)
    if use_cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary = path.with_suffix(f".{os.getpid()}.tmp.npy")
        np.save(temporary, world.get_state())
        temporary.replace(path)
    return False
