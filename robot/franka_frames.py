"""The frames on the Panda's flange, and the one place that converts between them.

Three frames matter, and each part of the stack speaks a different one:
- the flange F: where our finger is mounted; the ball centre sits `flange_to_ball` m along F's z.
- Desk's end effector EE: libfranka's `O_T_EE` — what `Panda.get_pose()` returns and what
  `move_to_pose` and the `CartesianImpedance` controller command — is this frame, placed on the
  flange by `F_T_EE = F_T_NE · NE_T_EE` (F_T_NE is Desk's end-effector setting, NE_T_EE is what
  `Robot.setEE` sets, identity unless someone called it). Desk's choice, not ours: a lab that
  mounts a finger on the bare flange and keeps "Franka Hand" in Desk has O_T_EE 0.1034 m below
  the flange.
- the hand's tool point H: panda-py's kinematics (`fk`, `ik`, `ik_full`) always compute the
  Franka Hand's tool point, 0.1034 m along F's z and turned −45° about it, whatever Desk says
  (`ik` uses 0.1034 m; `fk` 0.103 m, 0.4 mm short).

Poses are 4×4 base-frame matrices named a_T_b; libfranka stores them as 16 numbers column-major,
and the config uses the same layout so a value read from the robot can be pasted in.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .geometry import invert_pose

HAND_TCP_OFFSET = 0.1034  # m: the Franka Hand's tool point along the flange's z (libfranka, Desk)
_C = float(np.sqrt(0.5))
# libfranka's F_T_NE for the Franka Hand (column-major): Rz(−45°), 0.1034 m along the flange's z.
FRANKA_HAND_F_T_EE: tuple[float, ...] = (_C, -_C, 0, 0, _C, _C, 0, 0, 0, 0, 1, 0, 0, 0, HAND_TCP_OFFSET, 1)
FLANGE_F_T_EE: tuple[float, ...] = tuple(float(v) for v in np.eye(4).ravel(order="F"))  # Desk: no hand
F_T_HAND = np.asarray(FRANKA_HAND_F_T_EE, float).reshape(4, 4, order="F")  # panda-py's fk/ik frame
MAX_FRAME_ERROR_M = 0.001  # Desk's frame and the config's may differ by this much at connect
MAX_FRAME_ERROR_DEG = 0.5  # …and by this much in rotation (1 mm at a 0.11 m lever)


def pose_from_column_major(values: Sequence[float]) -> np.ndarray:
    """A libfranka 16-number column-major transform as a 4×4 matrix."""
    return np.asarray(values, float).reshape(4, 4, order="F")


def describe(F_T_EE: np.ndarray) -> str:
    """A frame on the flange in words: 'Franka Hand', 'the flange' or its offset and turn."""
    for name, known in (("Franka Hand", F_T_HAND), ("the flange", np.eye(4))):
        if _close(F_T_EE, known):
            return f"{name}, {_offset(F_T_EE)}"
    return _offset(F_T_EE)


def _offset(F_T_EE: np.ndarray) -> str:
    x, y, z = F_T_EE[:3, 3] * 1000
    yaw = np.degrees(np.arctan2(F_T_EE[1, 0], F_T_EE[0, 0]))
    return f"EE at ({x:.1f}, {y:.1f}, {z:.1f}) mm from the flange turned {yaw:.0f}° about its z"


def frame_error(a_T_b: np.ndarray, a_T_c: np.ndarray) -> tuple[float, float]:
    """How far apart two frames are: translation (m) and rotation angle (degrees)."""
    translation = float(np.linalg.norm(a_T_b[:3, 3] - a_T_c[:3, 3]))
    relative = a_T_b[:3, :3].T @ a_T_c[:3, :3]
    angle = float(np.degrees(np.arccos(np.clip((np.trace(relative) - 1) / 2, -1.0, 1.0))))
    return translation, angle


def _close(a: np.ndarray, b: np.ndarray) -> bool:
    translation, angle = frame_error(a, b)
    return translation <= MAX_FRAME_ERROR_M and angle <= MAX_FRAME_ERROR_DEG


@dataclass(frozen=True)
class ToolFrames:
    """Desk's end effector (`F_T_EE`, 4×4) and the finger ball on the flange: every conversion
    between the flange, Desk's EE, panda-py's hand tool point and the ball centre is here."""

    F_T_EE: np.ndarray
    flange_to_ball: float  # m along the flange's z, from its face to the ball centre

    def matches(self, robot_F_T_EE: np.ndarray) -> bool:
        """True if the robot's F_T_EE is this one within 1 mm and 0.5°."""
        return _close(self.F_T_EE, robot_F_T_EE)

    # --- flange ↔ Desk's EE (what libfranka reports and commands) --------------------------
    def ee_from_flange(self, base_T_flange: np.ndarray) -> np.ndarray:
        return np.asarray(base_T_flange, float) @ self.F_T_EE

    def flange_from_ee(self, base_T_ee: np.ndarray) -> np.ndarray:
        return np.asarray(base_T_ee, float) @ invert_pose(self.F_T_EE)

    # --- flange ↔ panda-py's kinematics (fk, ik, ik_full) -----------------------------------
    def hand_from_flange(self, base_T_flange: np.ndarray) -> np.ndarray:
        return np.asarray(base_T_flange, float) @ F_T_HAND

    def flange_from_hand(self, base_T_hand: np.ndarray) -> np.ndarray:
        return np.asarray(base_T_hand, float) @ invert_pose(F_T_HAND)

    # --- flange ↔ the finger ball ------------------------------------------------------------
    def ball_from_flange(self, base_T_flange: np.ndarray) -> np.ndarray:
        pose = np.asarray(base_T_flange, float)
        return pose[:3, 3] + pose[:3, 2] * self.flange_to_ball

    @property
    def hand_to_ball(self) -> float:
        """The ball centre along the hand tool point's z (the flange's z): what `PandaReach`,
        which solves panda-py's IK for the hand tool point, calls its finger length."""
        return self.flange_to_ball - HAND_TCP_OFFSET

    def ee_for_hand(self, base_T_hand: np.ndarray) -> np.ndarray:
        """The EE pose to command so panda-py's hand tool point lands on `base_T_hand`."""
        return self.ee_from_flange(self.flange_from_hand(base_T_hand))

    def ball_from_ee(self, base_T_ee: np.ndarray) -> np.ndarray:
        """Where the ball centre is for a reported O_T_EE."""
        return self.ball_from_flange(self.flange_from_ee(base_T_ee))
