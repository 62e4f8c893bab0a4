"""Seeded initial states for the thesis's two tasks, built once and cached on disk.

- flat: the cloth as built, settled — the reference the thesis measures before making wrinkles.
- easy: 10–16 short seeded inward pushes from the edges (any that folds the cloth over or
  raises a ridge above 2.5 cm undone), a 3 s settle, centred: wrinkles and buckles only,
  which 2D pushes can remove.
- hard: one seeded corner folded flat onto the cloth first (grasped by a temporary weld, laid
  over along an arc, released), then the easy crumpling. Only the two corners whose crease runs
  along the flex grid's triangle diagonals are folded (`FOLDABLE_CORNERS`): the grid splits every
  cell along the same (+1, +1) diagonal, so a crease across it is a staircase of cell edges that
  cannot bend sharp, and corners 0 and 3 stand in a 3–4 cm loop however they are laid or pressed.
  Half the seeds then turn the folded cloth a quarter turn, so the flap lies at any of the four
  corners of the table's view.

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

from ..tasks import TASKS as TRIAL_TASKS
from ..tasks import TaskName as TrialTask
from . import mesh
from .model import apply_lighting, build_xml
from .world import SimExploded, SimWorld

TaskName = Literal["flat"] | TrialTask  # "flat": the reference the trial tasks are measured against
TASKS: tuple[TaskName, ...] = ("flat", *TRIAL_TASKS)
BUILDER_VERSION = 4
CRUMPLE_PUSHES = (10, 17)  # [low, high) short inward pushes per crumpled state
ATTEMPTS = 30  # pushes drawn at most per state (easy undoes those that fold the cloth over)
MAX_FLIPPED = 0.015  # share of triangles the crumpling may turn upside down
MAX_RIDGE = 0.025  # m: highest vertex the crumpling may leave
SETTLE_S = 3.0  # s the crumpled cloth rests before it is saved: a hard fold can take 2.5 s to settle
# Corners whose fold crease (perpendicular to the corner's diagonal) lies along the grid's
# triangle diagonals, so it can bend sharp and the flap lies flat on the lower layer.
FOLDABLE_CORNERS = (1, 2)


@dataclass(frozen=True)
class Push:
    start: tuple[float, float]
    end: tuple[float, float]


def edge_vertices(grid: int) -> np.ndarray:
    """Flex indices of the grid's outline (vertex ix·n + iy), corners included."""
    ix, iy = np.divmod(np.arange(grid * grid), grid)
    return np.flatnonzero((ix == 0) | (iy == 0) | (ix == grid - 1) | (iy == grid - 1))


def crumple(world: SimWorld, rng: np.random.Generator) -> list[Push]:
    """Many short inward pushes (`CRUMPLE_PUSHES`), each planned on the cloth as it lies after
    the previous ones: start 2–4 cm inside a random outline vertex, head for the cloth's
    centroid ± 25°, 2–3.5 cm long. Short compressions make low ridges and buckles.

    A push that turns more than `MAX_FLIPPED` of the triangles upside down (beyond those a hard
    task's fold already flipped) or raises a ridge above `MAX_RIDGE` (or above the fold) is
    undone and another drawn (at most `ATTEMPTS` draws in all), as a person making "wrinkles
    only" would smooth a fold-over out.
    """
    outline = edge_vertices(world.config.grid)
    tris = mesh.triangles(world.model)
    rest = world.config.rest_positions()
    pushes: list[Push] = []
    wanted = int(rng.integers(*CRUMPLE_PUSHES))
    vertices = world.cloth_vertices()
    max_flipped = mesh.flipped_fraction(vertices, rest, tris) + MAX_FLIPPED
    max_ridge = max(MAX_RIDGE, float(vertices[:, 2].max()))
    for _ in range(ATTEMPTS):
        if len(pushes) == wanted:
            break
        vertices = world.cloth_vertices()[:, :2]
        edge = vertices[int(rng.choice(outline))]
        inward = vertices.mean(axis=0) - edge
        inward /= np.linalg.norm(inward)
        angle = float(rng.uniform(-0.45, 0.45))
        rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        start = edge + inward * float(rng.uniform(0.02, 0.04))
        end = start + rotation @ inward * float(rng.uniform(0.02, 0.035))
        push = Push(tuple(start), tuple(end))
        before = world.get_state()
        world.press_drag_lift(np.array(push.start), np.array(push.end), honour_stop=False)
        after = world.cloth_vertices()
        if mesh.flipped_fraction(after, rest, tris) > max_flipped or after[:, 2].max() > max_ridge:
            world.set_state(before)
            continue
        pushes.append(push)
    return pushes


def centre(world: SimWorld) -> None:
    """Translate the cloth so its bounding box is centred where the flat cloth lies."""
    world.shift_cloth(np.asarray(world.config.cloth_center) - mesh.footprint_centre(world.cloth_vertices()))


def build_task(world: SimWorld, task: TaskName, seed: int) -> None:
    """Put `world` into the task's initial state, simulating it from the flat cloth.

    The e-stop does not interrupt a build (the pushes ignore it), so a built state is always the
    whole recipe; the caller decides whether to cache it.
    """
    if task not in TASKS:
        raise ConfigError(f"unknown task {task!r}: choose one of {', '.join(TASKS)}")
    world.reset_flat()
    if task == "flat":
        return
    rng = np.random.default_rng([seed, TASKS.index(task)])
    if task == "hard":
        corner = FOLDABLE_CORNERS[int(rng.integers(len(FOLDABLE_CORNERS)))]
        corner_xy = np.array(world.config.rest_position(world.config.corner_vertices[corner])[:2])
        center = np.array(world.config.cloth_center)
        landing = corner_xy + (center - corner_xy) * float(rng.uniform(0.9, 1.1))
        world.fold_corner(corner, landing)  # it lies flat as laid: no ironing (drags roll it up)
        world.turn_cloth(int(rng.integers(2)))  # a quarter turn puts the flap at corner 0 or 3
    crumple(world, rng)
    world.simulate(SETTLE_S)
    centre(world)
    world.check_sane()


def check_state(world: SimWorld, state: np.ndarray) -> None:
    """Refuse a cached state that is not a settled cloth of this world: wrong size, NaN, or a
    cloth off the table or far from centre (ValueError: the caller rebuilds)."""
    if state.shape != world.get_state().shape or not np.all(np.isfinite(state)):
        raise ValueError("cached state has the wrong size or is not finite")
    world.set_state(state)
    try:
        world.check_sane()
    except SimExploded as error:
        raise ValueError(str(error)) from error
    if np.linalg.norm(mesh.footprint_centre(world.cloth_vertices()) - world.config.cloth_center) > 0.01:
        raise ValueError("cached cloth is not centred")


def cache_dir() -> Path:
    return Path(os.environ.get("MWORD_CACHE", Path.home() / ".cache" / "mword-console" / "sim"))


def cache_path(world: SimWorld, task: TaskName, seed: int) -> Path:
    key = hashlib.sha1(f"{BUILDER_VERSION}|{build_xml(world.config)}".encode()).hexdigest()[:12]
    return cache_dir() / f"{task}-seed{seed}-{key}.npy"


def load_task(world: SimWorld, task: TaskName, seed: int, use_cache: bool = True) -> bool:
    """Restore the task's initial state, building (and caching) it if needed, and light the
    scene for the seed. True if cached."""
    apply_lighting(world.model, seed)
    path = cache_path(world, task, seed)
    if use_cache and path.is_file():
        try:
            check_state(world, np.load(path))
            return True
        except (ValueError, OSError):
            path.unlink(missing_ok=True)  # a stale, truncated or broken cache file: rebuild it
    build_task(world, task, seed)
    if use_cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary = path.with_suffix(f".{os.getpid()}.tmp.npy")
        np.save(temporary, world.get_state())
        temporary.replace(path)
    return False
