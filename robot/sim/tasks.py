"""Seeded initial states for the thesis's two tasks, built once and cached on disk.

- flat: the cloth as built, settled — the reference the thesis measures before making wrinkles.
- easy: a seeded mix of strokes that owe nothing to any policy's pushes — compressions in uniform
  directions from interior points, twists of a region, drags across the middle, some starting
  where the last ended and crossing its wrinkles — drawn until the cloth's relative coverage is
  down to a seeded target (rC 0.76–0.86), each undone if it folds the cloth over, raises a ridge
  above 4 cm or does not crumple; a 1.5 s settle, centred: wrinkles and buckles only, which 2D
  pushes can remove. (The builder before issue 25 pushed only inward from the edges, which any
  outward push undoes.)
- hard: one seeded corner folded flat onto the cloth first (grasped by a temporary weld, laid
  over along an arc, released), then up to 3 strokes of the same mix with ridges under 2.5 cm
  and a 5 s settle. Only the two corners whose crease runs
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
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from perception.errors import ConfigError

from ..progress import Progress, StepCounter
from ..tasks import TASKS as TRIAL_TASKS
from ..tasks import TaskName as TrialTask
from . import mesh
from .appearance import apply_appearance
from .model import build_xml
from .world import SimExploded, SimWorld

TaskName = Literal["flat"] | TrialTask  # "flat": the reference the trial tasks are measured against
TASKS: tuple[TaskName, ...] = ("flat", *TRIAL_TASKS)
BUILDER_VERSION = 6
# Each seed draws the relative coverage its crumpling aims at (uniform in the range); strokes are
# drawn until the cloth is there, `MAX_STROKES` are kept or `ATTEMPTS` drawn.
TARGET_RC = {"easy": (0.76, 0.86), "hard": (0.66, 0.76)}
MAX_STROKES = {"easy": 5, "hard": 3}
# Strokes drawn at most per state (those that fold over or do not crumple are undone). Under hard's
# low ridge cap most strokes are undone, and ten draws made a hard build 28 s (bench/sim.py).
ATTEMPTS = {"easy": 10, "hard": 5}
GIVE_UP = 4  # undone strokes in a row that end the crumpling: the cloth holds no more without folding
MIN_GATHER = 0.01  # rC a kept stroke must take away: a random stroke flattens about as often as not
MAX_FLIPPED = 0.015  # share of triangles the crumpling may turn upside down
# m: highest vertex the crumpling may leave. Easy's wrinkles may stand tall (most strokes that gather
# rC 0.05–0.13 raise 30–38 mm ridges); on the hard task's fold they stay as low as the old builder's,
# so crumples riding over the flap do not stand it up (its vertices 90 % under 18 mm).
MAX_RIDGE = {"easy": 0.04, "hard": 0.025}
# s the crumpled cloth rests before it is saved: a hard fold under interior strokes still crept
# +0.012 rC in the next 5 s after a 3 s settle (dev hard seed 5), +0.002 after a 5 s one
SETTLE_S = {"easy": 1.5, "hard": 5.0}
INTERIOR = 3  # grid cells a stroke starts inside the outline (5 cm on the 0.4 m cloth)
# The builder's strokes run with fewer solver iterations than a trial's pushes: CG stops at its
# iteration cap on nearly every step of a drag (tolerance 1e-6 is never met), and 50 instead of 100
# made a crumpling drag 1.5 × faster; the settle and everything after it use the world's own
# settings, so a built state relaxes under the physics a trial runs.
BUILD_ITERATIONS = 50
BUILD_SPEED = 0.35  # m/s the builder drags (a trial's pushes run at 0.25)
OVERLAP = 0.3  # chance a stroke starts where the last one ended and crosses it
# Corners whose fold crease (perpendicular to the corner's diagonal) lies along the grid's
# triangle diagonals, so it can bend sharp and the flap lies flat on the lower layer.
FOLDABLE_CORNERS = (1, 2)
StrokeKind = Literal["compress", "twist", "across"]
STROKE_KINDS: tuple[StrokeKind, ...] = ("compress", "twist", "across")
SETTLE_TICKS = 5  # progress reports during the settle (a hard settle is a fifth of its build)


@dataclass(frozen=True)
class Stroke:
    """One press–drag–lift of the builder along a finger-centre polyline (K, 2)."""

    kind: StrokeKind
    path: tuple[tuple[float, float], ...]


def _unit(angle: float) -> np.ndarray:
    return np.array([np.cos(angle), np.sin(angle)])


def interior_vertices(grid: int) -> np.ndarray:
    """Flex indices (vertex ix·n + iy) at least `INTERIOR` cells inside the outline."""
    ix, iy = np.divmod(np.arange(grid * grid), grid)
    inside = (ix >= INTERIOR) & (iy >= INTERIOR) & (ix < grid - INTERIOR) & (iy < grid - INTERIOR)
    return np.flatnonzero(inside)


def draw_stroke(
    vertices: np.ndarray, rng: np.random.Generator, kind: StrokeKind, start: np.ndarray
) -> Stroke:
    """A stroke of `kind` from `start`, in a direction that owes nothing to the cloth's outline or
    centre (uniform), so no policy's push — inward, outward or along a wrinkle — is its inverse:

    - compress: a 3–6 cm straight drag; the cloth ahead of the finger buckles across it.
    - twist: a 60–110° arc about a point 4–7 cm to one side, a region swung about a pinned
      middle: curved, crossing wrinkles.
    - across: a 7–10 cm drag through the cloth's middle from 6–9 cm beside it, which
      gathers the far half.
    """
    heading = float(rng.uniform(0, 2 * np.pi))
    if kind == "compress":
        end = start + _unit(heading) * float(rng.uniform(0.06, 0.10))
        return Stroke(kind, (tuple(start), tuple(end)))
    if kind == "twist":
        radius, sweep = float(rng.uniform(0.05, 0.08)), np.radians(rng.uniform(70, 120))
        sweep *= float(rng.choice([-1.0, 1.0]))
        pivot = start + _unit(heading) * radius
        angles = heading + np.pi + np.linspace(0.0, sweep, 8)
        path = pivot + radius * np.column_stack([np.cos(angles), np.sin(angles)])
        return Stroke(kind, tuple(map(tuple, path)))
    middle = mesh.footprint_centre(vertices)
    begin = middle - _unit(heading) * float(rng.uniform(0.07, 0.10))
    end = begin + _unit(heading) * float(rng.uniform(0.10, 0.14))
    return Stroke(kind, (tuple(begin), tuple(end)))


def crumple(
    world: SimWorld, rng: np.random.Generator, task: TaskName, tick: Callable[[], None] = lambda: None
) -> list[Stroke]:
    """A seeded mix of strokes, each planned on the cloth as it lies after the previous ones:
    compressions in uniform directions from interior points, twists of a region, drags across
    the middle, and — with chance `OVERLAP` — a stroke starting where the last one ended,
    crossing its wrinkles. Strokes are drawn until the cloth's relative coverage is down to the
    seed's target (`TARGET_RC`), so difficulty is set by what the camera will measure, not by any
    policy.

    A stroke is undone and another drawn (at most `ATTEMPTS[task]` draws in all) if it turns more than
    `MAX_FLIPPED` of the triangles upside down (beyond those a hard task's fold already flipped),
    raises a ridge above `MAX_RIDGE` (or above the fold) — as a person making "wrinkles only"
    would smooth a fold-over out — or takes less than `MIN_GATHER` of rC away: a random stroke on
    crumpled cloth flattens it about as often as it crumples it (measured on dev seeds 0 and 5: a
    twist took a cloth from rC 0.83 back to 0.98). `GIVE_UP` undone strokes in a row end it: past
    rC ≈ 0.85 most strokes lean a ridge over (dev seed 1: 5 of 9 undone for > 1.5 % flipped).
    `tick` is called after each stroke drawn (the build's progress).
    """
    interior = interior_vertices(world.config.grid)
    tris = mesh.triangles(world.model)
    rest = world.config.rest_positions()
    center, extent = world.config.cloth_center, world.config.view_extent
    flat = mesh.top_coverage(rest, tris, center, extent)
    strokes: list[Stroke] = []
    target = float(rng.uniform(*TARGET_RC[task]))
    vertices = world.cloth_vertices()
    max_flipped = mesh.flipped_fraction(vertices, rest, tris) + MAX_FLIPPED
    max_ridge = max(MAX_RIDGE[task], float(vertices[:, 2].max()))
    relative = mesh.top_coverage(vertices, tris, center, extent) / flat
    undone = 0
    for _ in range(ATTEMPTS[task]):
        if len(strokes) == MAX_STROKES[task] or relative <= target or undone == GIVE_UP:
            break
        vertices = world.cloth_vertices()
        kind = STROKE_KINDS[int(rng.choice(len(STROKE_KINDS), p=[0.5, 0.3, 0.2]))]
        if strokes and rng.random() < OVERLAP:
            start = np.array(strokes[-1].path[-1])
        else:
            start = vertices[int(rng.choice(interior)), :2]
        stroke = draw_stroke(vertices, rng, kind, start)
        before = world.get_state()
        world.press_drag_path(np.array(stroke.path), speed=BUILD_SPEED, honour_stop=False)
        tick()
        after = world.cloth_vertices()
        gathered = mesh.top_coverage(after, tris, center, extent) / flat
        if (
            mesh.flipped_fraction(after, rest, tris) > max_flipped
            or after[:, 2].max() > max_ridge
            or gathered > relative - MIN_GATHER
        ):
            world.set_state(before)
            undone += 1
            continue
        strokes.append(stroke)
        relative, undone = gathered, 0
    return strokes


def centre(world: SimWorld) -> None:
    """Translate the cloth so its bounding box is centred where the flat cloth lies."""
    world.shift_cloth(np.asarray(world.config.cloth_center) - mesh.footprint_centre(world.cloth_vertices()))


def build_steps(task: TaskName) -> int:
    """The steps a build reports: the fold (hard), each stroke it may draw, the settle's ticks."""
    if task == "flat":
        return 0
    return (task == "hard") + ATTEMPTS[task] + SETTLE_TICKS


def settle(world: SimWorld, seconds: float, counter: StepCounter) -> None:
    """`world.simulate(seconds)`, advancing `counter` SETTLE_TICKS times on the way."""
    steps = max(1, int(round(seconds / world.model.opt.timestep)))
    every = max(1, steps // SETTLE_TICKS)

    def on_step(i: int) -> None:
        if (i + 1) % every == 0:
            counter.advance()

    world.simulate(seconds, on_step=on_step)


def build_task(world: SimWorld, task: TaskName, seed: int, progress: Progress | None = None) -> None:
    """Put `world` into the task's initial state, simulating it from the flat cloth; `progress`
    hears each of its `build_steps` (a first build takes 17–140 s: nobody should wait blind).

    The e-stop does not interrupt a build (the pushes ignore it), so a built state is always the
    whole recipe; the caller decides whether to cache it. An exception raised by `progress`
    abandons the build (the world is then in no defined state).
    """
    if task not in TASKS:
        raise ConfigError(f"unknown task {task!r}: choose one of {', '.join(TASKS)}")
    world.reset_flat()
    if task == "flat":
        return
    counter = StepCounter(f"{task} seed {seed}", build_steps(task), progress)
    rng = np.random.default_rng([seed, TASKS.index(task)])
    if task == "hard":
        corner = FOLDABLE_CORNERS[int(rng.integers(len(FOLDABLE_CORNERS)))]
        corner_xy = np.array(world.config.rest_position(world.config.corner_vertices[corner])[:2])
        center = np.array(world.config.cloth_center)
        landing = corner_xy + (center - corner_xy) * float(rng.uniform(0.9, 1.1))
        world.fold_corner(corner, landing)  # it lies flat as laid: no ironing (drags roll it up)
        world.turn_cloth(int(rng.integers(2)))  # a quarter turn puts the flap at corner 0 or 3
        counter.advance()
    iterations = int(world.model.opt.iterations)
    world.model.opt.iterations = min(iterations, BUILD_ITERATIONS)
    try:
        crumple(world, rng, task, counter.advance)
    finally:
        world.model.opt.iterations = iterations
    counter.advance(build_steps(task) - SETTLE_TICKS - counter.done)  # strokes not drawn
    settle(world, SETTLE_S[task], counter)
    counter.finish()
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


def load_task(
    world: SimWorld, task: TaskName, seed: int, use_cache: bool = True, progress: Progress | None = None
) -> bool:
    """Restore the task's initial state, building (and caching) it if needed — `progress` hears
    a build's steps — and dress the scene for the seed (`appearance`). True if cached."""
    apply_appearance(world.model, seed)
    path = cache_path(world, task, seed)
    if use_cache and path.is_file():
        try:
            check_state(world, np.load(path))
            return True
        except (ValueError, OSError):
            path.unlink(missing_ok=True)  # a stale, truncated or broken cache file: rebuild it
    build_task(world, task, seed, progress)
    if use_cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary = path.with_suffix(f".{os.getpid()}.tmp.npy")
        np.save(temporary, world.get_state())
        temporary.replace(path)
    return False
