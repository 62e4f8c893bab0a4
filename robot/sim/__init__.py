"""The simulated fallback: a MuJoCo cloth on a table, a ball finger and a top-down camera.

`SimWorld` owns the physics; `SimCamera` renders it as a `Camera`; `SimRobot` pushes it as a
`Robot`; `tasks` builds the seeded easy/hard initial states (cached on disk).
"""

from .model import SimConfig
from .world import SimWorld

__all__ = ["SimConfig", "SimWorld"]
