"""The simulated fallback: a MuJoCo cloth on a table, a ball finger and a top-down camera.

`SimWorld` owns the physics; `SimCamera` renders it as a `Camera`; `SimRobot` pushes it as a
`Robot`; `tasks` builds the seeded easy/hard initial states (cached on disk); `rig` assembles them.
MuJoCo reads MUJOCO_GL once, at its own import, so the headless GL backend is chosen here, before
any module of this package imports mujoco.
"""

from .gl import choose_gl_backend

choose_gl_backend()

from .model import SimConfig  # noqa: E402  (after the GL choice)
from .world import SimWorld  # noqa: E402

__all__ = ["SimConfig", "SimWorld"]
