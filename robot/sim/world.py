"""The MuJoCo cloth world: physics state and the finger motions everything else is built from.

One lock guards model and data, so a renderer thread can draw a consistent snapshot between
physics chunks while a push runs on another thread. Finger moves through free air are teleports
(the finger touches nothing there, and skipping that flight keeps one push near a second of wall
time); everything that touches the cloth is simulated.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from perception.errors import MwordError

from . import mesh
from .appearance import paint
from .model import SimConfig, build_xml

STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION
CLEARANCE = 0.01  # m of air between the finger and the highest cloth point when moving above it
TOUCH_GAP = 0.002  # m of air under the finger where a press starts
# m/s: RMS vertex speed below which the cloth counts as at rest (`settle`). Measured after oracle
# pushes on dev seeds (easy 1, 2, hard 1): stopping there left the coverage within 0.002 of where
# 0.8 s more settling took it, as close as the fixed 0.2 s settle it replaces, and took 0–24 steps
# on easy instead of 25 (a flap still sliding on hard takes longer, up to the cap).
STILL_SPEED = 0.005


@dataclass(frozen=True)
class Press:
    """A finger pressed on the cloth by `SimWorld.press`, for `SimWorld.drag_lift`."""

    above: float  # finger-centre height clear of the cloth before the press: where the lift goes
    lowest_z: float  # the finger centre's lowest z during the press
    completed: bool  # False if the e-stop ended the press: no drag follows


class SimExploded(MwordError, RuntimeError):
    """The cloth left the table or went NaN: the physics state is unusable."""


def _xyz(values: np.ndarray) -> tuple[float, float, float]:
    return float(values[0]), float(values[1]), float(values[2])


class SimWorld:
    def __init__(self, config: SimConfig = SimConfig()) -> None:
        self.config = config
        self.model = mujoco.MjModel.from_xml_string(build_xml(config))
        paint(self.model)
        self.data = mujoco.MjData(self.model)
        self.lock = threading.RLock()
        self._finger_qpos = self.model.joint("finger_x").qposadr[0]
        self._finger_dof = self.model.joint("finger_x").dofadr[0]
        self._grasp_mocaps = [self.model.body(f"grasp_{i}").mocapid[0] for i in range(4)]
        self._grasp_eqs = [self.model.equality(f"grasp_{i}").id for i in range(4)]
        vertex_bodies = self.model.flex_vertbodyid[: self.model.flex_vertnum[0]]
        self._vertex_joints = np.concatenate(
            [
                np.arange(self.model.body_jntadr[b], self.model.body_jntadr[b] + self.model.body_jntnum[b])
                for b in vertex_bodies
            ]
        )
        self.stop_requested = threading.Event()
        self.version = 0  # bumped by every change of the physics state: lets the camera skip re-renders
        self.reader_waiting = threading.Event()  # set by a renderer blocked on `lock` (see simulate)
        self.last_lowest_z = float("nan")  # finger-centre lowest z of the last press_drag_lift
        self._vertex_dofs = self.model.jnt_dofadr[self._vertex_joints]
        self._ball = self.model.geom("ball").id
        self.reset_flat()

    # --- state ---------------------------------------------------------------------------
    def reset_flat(self) -> None:
        """The cloth lying flat where the model puts it, finger at home, settled briefly."""
        with self.lock:
            mujoco.mj_resetData(self.model, self.data)
            self.teleport_finger(self.config.home)
            self.simulate(0.2)

    def get_state(self) -> np.ndarray:
        with self.lock:
            state = np.empty(mujoco.mj_stateSize(self.model, STATE_SPEC))
            mujoco.mj_getState(self.model, self.data, state, STATE_SPEC)
            return state

    def set_state(self, state: np.ndarray) -> None:
        with self.lock:
            mujoco.mj_setState(self.model, self.data, np.asarray(state, float), STATE_SPEC)
            mujoco.mj_forward(self.model, self.data)
            self.version += 1

    def cloth_vertices(self) -> np.ndarray:
        with self.lock:
            return self.data.flexvert_xpos.copy()

    def shift_cloth(self, shift_xy: np.ndarray) -> None:
        """Translate the whole cloth on the table (every vertex's slide joints), shape and
        plasticity unchanged: the task builder centres a crumpled cloth with it."""
        shift = np.array([shift_xy[0], shift_xy[1], 0.0])
        with self.lock:
            addresses = self.model.jnt_qposadr[self._vertex_joints]
            self.data.qpos[addresses] += self.model.jnt_axis[self._vertex_joints] @ shift
            mujoco.mj_forward(self.model, self.data)
            self.version += 1

    def turn_cloth(self, quarter_turns: int) -> None:
        """Turn the whole cloth on the table by quarter turns about its bounding-box centre (a rigid
        motion: shape, velocities and plasticity go with it). The task builder folds only corners
        whose crease the mesh can make sharp and turns the result, so a flap lies at any corner."""
        cos, sin = round(np.cos(np.pi / 2 * quarter_turns)), round(np.sin(np.pi / 2 * quarter_turns))
        rotation = np.array([[cos, -sin, 0.0], [sin, cos, 0.0], [0.0, 0.0, 1.0]])
        with self.lock:
            joints = self._vertex_joints.reshape(-1, 3)  # each vertex body slides along x, y, z
            positions, velocities = self.model.jnt_qposadr[joints], self.model.jnt_dofadr[joints]
            origin = self.model.body_pos[self.model.flex_vertbodyid[: self.model.flex_vertnum[0]]]
            current = origin + self.data.qpos[positions]
            middle = np.append(mesh.footprint_centre(current), 0.0)
            self.data.qpos[positions] = middle + (current - middle) @ rotation.T - origin
            self.data.qvel[velocities] = self.data.qvel[velocities] @ rotation.T
            mujoco.mj_forward(self.model, self.data)
            self.version += 1

    def finger_position(self) -> np.ndarray:
        with self.lock:
            return self.data.qpos[self._finger_qpos : self._finger_qpos + 3].copy()

    def check_sane(self) -> None:
        vertices = self.cloth_vertices()
        if not np.all(np.isfinite(vertices)):
            raise SimExploded("the cloth simulation produced NaN; reset the task")
        if vertices[:, 2].min() < -0.01 or vertices[:, 2].max() > 0.5:
            raise SimExploded("a cloth vertex left the table surface; reset the task")

    # --- stepping ------------------------------------------------------------------------
    def simulate(
        self,
        seconds: float,
        on_step: Callable[[int], None] | None = None,
        until: threading.Event | None = None,
        done: Callable[[], bool] | None = None,
    ) -> bool:
        """Advance physics; `on_step(i)` may change controls before each step. Once `until` is
        set no further step starts (the one running finishes), so an e-stop ends the motion
        within one physics step. `done()`, asked before each step, ends the motion early when
        what it waits for has happened (`settle`, the lift). True if every step ran or `done`
        ended it, False if `until` did.

        Ends with mj_forward so positions, contacts and renders describe the state reached
        (after mj_step they lag it by one step), exactly as after `set_state`.
        """
        steps = max(1, int(round(seconds / self.model.opt.timestep)))
        completed = True
        for i in range(steps):
            if until is not None and until.is_set():
                completed = False
                break
            if done is not None and done():
                break
            with self.lock:
                if on_step is not None:
                    on_step(i)
                mujoco.mj_step(self.model, self.data)
                self.version += 1
            if self.reader_waiting.is_set():  # locks are not fair: hand the lock to a waiting renderer
                time.sleep(0.0002)
        with self.lock:
            mujoco.mj_forward(self.model, self.data)
            self.version += 1
        return completed

    def cloth_speed(self) -> float:
        """RMS speed of the cloth's vertices (m/s): the square root of their mean kinetic energy
        per unit mass."""
        with self.lock:
            velocities = self.data.qvel[self._vertex_dofs].reshape(-1, 3)
            return float(np.sqrt((velocities**2).sum(axis=1).mean()))

    def settle(self, max_seconds: float, still_speed: float = STILL_SPEED) -> float:
        """Let the cloth rest until its RMS vertex speed is below `still_speed` or `max_seconds`
        have passed, whichever is first; returns the simulated seconds. A fixed settle wastes
        physics steps on cloth that stopped moving and ends on cloth still sliding; this one is
        the same for every policy (it watches only the cloth)."""
        start = self.data.time
        self.simulate(max_seconds, done=lambda: self.cloth_speed() < still_speed)
        return float(self.data.time - start)

    def finger_touches(self) -> bool:
        """True if the finger's ball is in contact with anything (cloth or table)."""
        with self.lock:
            contacts = self.data.contact[: self.data.ncon]
            return bool(np.any((contacts.geom[:, 0] == self._ball) | (contacts.geom[:, 1] == self._ball)))

    def teleport_finger(self, position: tuple[float, float, float] | np.ndarray) -> None:
        with self.lock:
            sl = slice(self._finger_qpos, self._finger_qpos + 3)
            self.data.qpos[sl] = position
            self.data.qvel[self._finger_dof : self._finger_dof + 3] = 0
            self.data.ctrl[:3] = position
            mujoco.mj_forward(self.model, self.data)
            self.version += 1

    def clear_height(self) -> float:
        """Finger-centre height that clears the whole cloth."""
        return float(self.cloth_vertices()[:, 2].max()) + self.config.finger_radius + CLEARANCE

    def touch_height(self, xy: np.ndarray) -> float:
        """Finger-centre height just above the cloth (or table) under `xy`: the press starts
        there, so the finger lands slowly instead of dropping through the cloth onto the table."""
        vertices = self.cloth_vertices()
        near = (
            np.linalg.norm(vertices[:, :2] - xy, axis=1)
            < self.config.finger_radius + 2 * self.config.vertex_radius
        )
        top = float(vertices[near, 2].max()) + self.config.vertex_radius if near.any() else 0.0
        return top + self.config.finger_radius + TOUCH_GAP

    # --- finger motions ------------------------------------------------------------------
    def press_drag_lift(
        self,
        start_xy: np.ndarray,
        end_xy: np.ndarray,
        speed: float = 0.25,
        press_time: float = 0.15,
        lift_time: float = 0.12,
        honour_stop: bool = True,
    ) -> list[tuple[float, float, float]]:
        """Press at start with the capped force, drag to end at `speed` m/s, lift: the straight
        case of `press_drag_path`."""
        path = np.array([start_xy, end_xy], float)
        return self.press_drag_path(path, speed, press_time, lift_time, honour_stop)

    def press_drag_path(
        self,
        path_xy: np.ndarray,
        speed: float = 0.25,
        press_time: float = 0.15,
        lift_time: float = 0.12,
        honour_stop: bool = True,
    ) -> list[tuple[float, float, float]]:
        """Press at the first point of the polyline `path_xy` (K, 2) with the capped force, drag
        along it at `speed` m/s, lift. Returns the finger path sampled along the drag and records
        the finger centre's lowest z in `last_lowest_z`. An e-stop (`stop_requested`) ends the press
        or drag within one physics step — the finger holds where it is, then lifts — unless
        `honour_stop` is False (the task builder: a state it builds must be the whole recipe, never
        a stopped half). The task builder's curved drags (twists) use the polyline."""
        path_xy = np.asarray(path_xy, float).reshape(-1, 2)
        pressed = self.press(path_xy[0], press_time, honour_stop)
        return self.drag_lift(pressed, path_xy, speed, lift_time, honour_stop)

    def press(self, start_xy: np.ndarray, press_time: float = 0.15, honour_stop: bool = True) -> Press:
        """The first part of `press_drag_path`: the finger lands at `start_xy` and presses. The
        mesh oracle presses once per start point, saves the state and drags every candidate from
        there (`drag_lift`), as if each had pressed on its own: the press does not depend on
        where the drag goes."""
        stop = self.stop_requested if honour_stop else None
        above = self.clear_height()
        self.teleport_finger((start_xy[0], start_xy[1], self.touch_height(start_xy)))
        press_target = -0.05  # below the table: the capped force, not the target, sets the press
        with self.lock:
            self.data.ctrl[2] = press_target
        lowest = [float(self.finger_position()[2])]
        z_index = self._finger_qpos + 2

        def track(_: int) -> None:
            lowest[0] = min(lowest[0], float(self.data.qpos[z_index]))

        completed = self.simulate(press_time, track, stop)
        return Press(above, min(lowest[0], float(self.finger_position()[2])), completed)

    def drag_lift(
        self,
        pressed: Press,
        path_xy: np.ndarray,
        speed: float = 0.25,
        lift_time: float = 0.12,
        honour_stop: bool = True,
    ) -> list[tuple[float, float, float]]:
        """The rest of `press_drag_path` after `press`: `drag`, then `lift_home`."""
        sampled = self.drag(pressed, path_xy, speed, honour_stop)
        self.lift_home(pressed, lift_time)
        return sampled

    def drag_steps(self, length: float, speed: float = 0.25) -> int:
        """Physics steps a drag of `length` m takes at `speed` m/s: the finger's target moves
        `speed` × timestep a step, the last step to the end."""
        return max(1, int(np.ceil(length / (speed * self.model.opt.timestep) - 1e-9)))

    def drag(
        self,
        pressed: Press,
        path_xy: np.ndarray,
        speed: float = 0.25,
        honour_stop: bool = True,
        steps: tuple[int, int | None] = (0, None),
    ) -> list[tuple[float, float, float]]:
        """Drag the pressed finger along `path_xy` (K, 2) — its first point is where it pressed —
        and hold it there; returns the finger path sampled along the drag.

        `steps` (first, end) runs only those steps of the drag (end None: to its end). The target
        moves at exactly `speed`, so a shorter drag along the same line is the longer one's first
        steps but its last: the mesh oracle runs their common steps once."""
        path_xy = np.asarray(path_xy, float).reshape(-1, 2)
        lengths = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path_xy, axis=0), axis=1))])
        stop = self.stop_requested if honour_stop else None
        lowest = [pressed.lowest_z]
        z_index = self._finger_qpos + 2
        step_length = speed * self.model.opt.timestep
        first, end = steps[0], self.drag_steps(lengths[-1], speed) if steps[1] is None else steps[1]
        sampled: list[tuple[float, float, float]] = []

        def ramp(i: int) -> None:
            lowest[0] = min(lowest[0], float(self.data.qpos[z_index]))
            along = min(float(lengths[-1]), step_length * (first + i + 1))
            self.data.ctrl[0] = np.interp(along, lengths, path_xy[:, 0])
            self.data.ctrl[1] = np.interp(along, lengths, path_xy[:, 1])
            if (first + i) % 5 == 0:
                sampled.append(_xyz(self.data.qpos[self._finger_qpos : self._finger_qpos + 3]))

        if pressed.completed and end > first:
            self.simulate((end - first) * self.model.opt.timestep, ramp, stop)
        self.last_lowest_z = min(lowest[0], float(self.finger_position()[2]))
        sampled.append(_xyz(self.finger_position()))
        return sampled

    def lift_home(self, pressed: Press, lift_time: float = 0.12) -> None:
        """Hold x, y where the finger is (an e-stopped drag does not run on), lift it clear of the
        cloth (`_lift`), teleport it home."""
        with self.lock:
            self.data.ctrl[0:2] = self.finger_position()[:2]
            self.data.ctrl[2] = pressed.above
        self._lift(lift_time)
        self.teleport_finger(self.config.home)

    def _lift(self, max_seconds: float) -> None:
        """Raise the finger (its z target already set) until it touches nothing and its ball is
        above the cloth under it, at most `max_seconds`; the rest of the way home is free air, a
        teleport like every move above the cloth. A fixed 0.12 s lift spent about 11 of its 15
        steps with the finger in the air."""

        def clear() -> bool:
            position = self.finger_position()
            return not self.finger_touches() and position[2] > self.touch_height(position[:2])

        self.simulate(max_seconds, done=clear)

    def fold_corner(
        self, corner: int, landing_xy: np.ndarray, height: float = 0.08, seconds: float = 1.2
    ) -> None:
        """Grasp a corner vertex with a temporary mocap weld, lay it over along an arc to
        `landing_xy`, lower it onto the cloth and let go (the thesis's hard-task fold)."""
        vertex = self.config.corner_vertices[corner]
        start = self.cloth_vertices()[vertex]
        landing = np.array([landing_xy[0], landing_xy[1], 3 * self.config.vertex_radius])
        mocap = self._grasp_mocaps[corner]
        with self.lock:
            self.data.mocap_pos[mocap] = start
            self.data.eq_active[self._grasp_eqs[corner]] = 1
        steps = max(1, int(seconds / self.model.opt.timestep))

        def arc(i: int) -> None:
            s = (i + 1) / steps
            point = start + (landing - start) * s
            point[2] += height * np.sin(np.pi * s)
            self.data.mocap_pos[mocap] = point

        self.simulate(seconds, arc)
        self.simulate(0.3)
        with self.lock:
            self.data.eq_active[self._grasp_eqs[corner]] = 0
        self.simulate(0.5)
