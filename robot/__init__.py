"""Everything that touches the world: Camera/Robot protocols, geometry, hardware and the sim.

Importing `robot` picks MuJoCo's headless GL backend first, since mujoco reads MUJOCO_GL once at
its own import.
"""

from .gl import choose_gl_backend

choose_gl_backend()
