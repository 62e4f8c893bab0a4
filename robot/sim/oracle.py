"""The mesh oracle: a lookahead planner that knows the cloth mesh — what pushing can achieve.

Candidates come from where the cloth is against where it should be: the flat cloth's shape is
fitted rigidly (2D Kabsch: rotation + translation) to the current vertices, and the vertices
farthest from their fitted flat positions are pushed toward them, each at two lengths. Each
candidate is executed on a private copy of the world (a second `SimWorld` of the same config,
restored with `set_state`) exactly as `SimRobot.push` runs it — press–drag–lift, then settling
until still — and scored by the mesh's top-view coverage inside the camera's view (`mesh.top_coverage`),
what the trial's rC measures; candidates within `COVERAGE_TIE` of the best are told apart by
wrinkle height (the mesh's `height_rms`), the second measure a trial records. Once the cloth has
slid off-centre a drag back toward the middle joins the candidates. The live world is only read.
A greedy farthest-vertex rule without the lookahead stalls at rC 0.94–0.98.

Throughput (bench/sim.py: 12.4 s a plan before): the candidates from one vertex share its press
and the steps their drags have in common (pressed and dragged once, saved, the rest of each
drag run from there: what running each push alone gives, to rounding), and
all are scored at the drag's end with the finger still down; only the `SCREENED` best are then
lifted, settled and scored again for the choice.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np

from ..protocols import TargetRefused
from . import mesh
from .model import SimConfig
from .robot import SETTLE_S
from .world import Press, SimWorld

MIN_SPACING = 0.05  # m between the vertices candidates start from
MIN_PUSH, MAX_PUSH = 0.03, 0.12  # m
LENGTH_FACTORS = (1.0, 1.6)  # push length per displacement; the cloth follows a drag by ~90 %
COVERAGE_TIE = 0.002  # relative coverage (share of the flat cloth's) within which height decides
# candidates lifted, settled and scored again after the screening at the drag's end (finger still
# down, so the cloth under it has not sprung back yet): the screen only has to keep the best among
# the first two; 2 rather than 1 also lets the wrinkle height break a near-tie
SCREENED = 2
BACK_OFF = 0.01  # m the press starts behind the vertex, so the ball covers it and cloth behind it
Fit = Callable[[np.ndarray, np.ndarray], "np.ndarray | None"]  # (start, end) -> end the robot runs, or None


def rigid_fit(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """`source` (N, 2) moved by the rotation + translation that best fits it onto `target`."""
    source_mean, target_mean = source.mean(axis=0), target.mean(axis=0)
    u, _, vt = np.linalg.svd((source - source_mean).T @ (target - target_mean))
    d = np.sign(np.linalg.det(u @ vt))
    rotation = (u @ np.diag([1.0, d]) @ vt).T
    return (source - source_mean) @ rotation.T + target_mean


def choose_index(coverages: list[float], heights: list[float], tie: float = COVERAGE_TIE) -> int:
    """The candidate with the best relative coverage, or, among those within `tie` of it, the one
    with the lowest wrinkle height: rC first, height second (issue 25)."""
    best = max(coverages)
    near = [i for i, coverage in enumerate(coverages) if coverage >= best - tie]
    return min(near, key=lambda i: (heights[i], -coverages[i]))


class MeshOracle:
    def __init__(self, config: SimConfig, candidates: int = 6, drag_speed: float = 0.25) -> None:
        self.config = config
        self.candidates = candidates
        self.drag_speed = drag_speed
        self.rest = config.rest_positions()
        self._lookahead: tuple[SimWorld, np.ndarray] | None = None  # built on first use: a second model
        self.flat_coverage = float("nan")  # m², set with the private copy

    def proposals(self, vertices: np.ndarray) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Candidate (start_xy, end_xy) finger-centre pushes for the cloth in `vertices`, the most
        displaced vertex first, each at every `LENGTH_FACTORS` length. Lazy: `plan` takes as many as
        it needs once the ones the robot cannot reach are skipped."""
        current = vertices[:, :2]
        goal = rigid_fit(self.rest[:, :2], current)
        displacement = goal - current
        distance = np.linalg.norm(displacement, axis=1)
        chosen: list[int] = []
        for vertex in np.argsort(-distance):
            if distance[vertex] < 1e-3:
                return
            if any(np.linalg.norm(current[vertex] - current[c]) < MIN_SPACING for c in chosen):
                continue
            chosen.append(int(vertex))
            direction = displacement[vertex] / distance[vertex]
            start = current[vertex] - direction * BACK_OFF
            for factor in LENGTH_FACTORS:
                length = float(np.clip(distance[vertex] * factor + BACK_OFF, MIN_PUSH, MAX_PUSH))
                yield start, start + direction * length

    def recentring_push(self, vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """A drag from the middle of the cloth's footprint toward where the flat cloth lies, or None
        if it lies there already (within `MIN_PUSH`).

        Pushes slide the light cloth a little each time, and after a few it can sit at the edge of
        the reach with the rest of its fold out there too (unseen hard seeds 100 and 102: 6–8 cm
        off-centre, every candidate refused), or at the edge of the camera's view (hard seed 18).
        Moving the cloth back brings them into reach and view."""
        centre = mesh.footprint_centre(vertices)
        offset = np.asarray(self.config.cloth_center, float) - centre
        distance = float(np.linalg.norm(offset))
        if distance < MIN_PUSH:
            return None
        return centre, centre + offset / distance * min(distance, MAX_PUSH)

    def _private_world(self) -> tuple[SimWorld, np.ndarray]:
        if self._lookahead is None:
            world = SimWorld(self.config)
            self._lookahead = (world, mesh.triangles(world.model))
            self.flat_coverage = self._coverage(world)  # built flat: what rC is relative to
        return self._lookahead

    def _coverage(self, world: SimWorld) -> float:
        """Top-view coverage (m²) inside the camera's view of the private copy's cloth: the trial's
        rC is measured by the camera, so cloth pushed out of view must count as lost (scored over
        the whole table, hard seed 18 slid its cloth out of view and ended at rC 0.76 while the
        mesh said 0.97)."""
        _, triangles = self._private_world()
        return mesh.top_coverage(
            world.cloth_vertices(), triangles, self.config.cloth_center, self.config.view_extent
        )

    def _dragged(
        self, state: np.ndarray, pushes: list[tuple[np.ndarray, np.ndarray]]
    ) -> list[tuple[float, np.ndarray, Press]]:
        """Each push run on the private copy from `state` up to the drag's end (the finger still
        down): the coverage then, the state and the press to lift from. Pushes from one start
        along one line (a vertex's lengths) share the press and the drag's common steps."""
        world, _ = self._private_world()
        dragged: list[tuple[float, np.ndarray, Press] | None] = [None] * len(pushes)
        lines: dict[tuple[float, ...], list[int]] = {}
        for i, (start, end) in enumerate(pushes):
            direction = (end - start) / max(float(np.linalg.norm(end - start)), 1e-12)
            lines.setdefault(tuple(np.round([*start, *direction], 9)), []).append(i)
        for line in lines.values():
            line.sort(key=lambda i: float(np.linalg.norm(pushes[i][1] - pushes[i][0])))
            start = pushes[line[0]][0]
            world.set_state(state)
            pressed = world.press(start)
            done = 0  # drag steps the saved state has run
            shared = world.get_state()
            for order, i in enumerate(line):
                path = np.array([start, pushes[i][1]])
                last = world.drag_steps(float(np.linalg.norm(path[1] - path[0])), self.drag_speed)
                if order:
                    world.set_state(shared)
                world.drag(pressed, path, self.drag_speed, steps=(done, last - 1))
                shared, done = world.get_state(), last - 1  # common to every longer push
                world.drag(pressed, path, self.drag_speed, steps=(done, last))
                dragged[i] = (self._coverage(world), world.get_state(), pressed)
        return [outcome for outcome in dragged if outcome is not None]

    def choose(self, state: np.ndarray, pushes: list[tuple[np.ndarray, np.ndarray]]) -> int:
        """Index of the push to send: screened on coverage at the drag's end, the `SCREENED` best
        lifted and settled, then the best coverage, the lower wrinkle height among near-ties
        (`choose_index`)."""
        world, _ = self._private_world()
        dragged = self._dragged(state, pushes)
        finalists = [int(i) for i in np.argsort([-coverage for coverage, _, _ in dragged])[:SCREENED]]
        coverages, heights = [], []
        for i in finalists:
            _, after, pressed = dragged[i]
            world.set_state(after)
            world.lift_home(pressed)
            world.settle(SETTLE_S)
            coverages.append(self._coverage(world) / self.flat_coverage)
            heights.append(mesh.height_rms(world.cloth_vertices(), float(self.rest[0, 2])))
        return finalists[choose_index(coverages, heights)]

    def plan(self, world: SimWorld, fit: Fit = lambda start, end: end) -> tuple[np.ndarray, np.ndarray]:
        """The best of `candidates` pushes (start_xy, end_xy) for the live `world`'s cloth, and of
        the `recentring_push` if the cloth has slid off-centre.

        `fit(start, end)` says what the robot would really run: the same end, a nearer one (the
        push shortened to the reach), or None (refused). Candidates are fitted before the lookahead,
        so the push simulated is the push sent; refused ones make room for the next proposal.
        Raises TargetRefused if none can be fitted."""
        with world.lock:
            state, vertices = world.get_state(), world.cloth_vertices()
        pushes: list[tuple[np.ndarray, np.ndarray]] = []
        for start, end in self.proposals(vertices):
            fitted = fit(start, end)
            if fitted is not None:
                pushes.append((start, np.asarray(fitted, float)))
            if len(pushes) == self.candidates:
                break
        recentre = self.recentring_push(vertices)
        if recentre is not None and (fitted := fit(*recentre)) is not None:
            pushes.append((recentre[0], np.asarray(fitted, float)))
        if not pushes:
            raise TargetRefused("every candidate push of the mesh oracle is one the robot refuses")
        return pushes[self.choose(state, pushes)]
