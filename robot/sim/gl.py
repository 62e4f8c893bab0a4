"""Pick MuJoCo's headless GL backend before mujoco is imported (it reads MUJOCO_GL once).

EGL (Mesa's software or a GPU driver) is preferred, OSMesa next. When neither library is found the
variable is left alone and `SimCamera` reports which Debian packages to install.
"""

from __future__ import annotations

import ctypes.util
import os

DEBIAN_GL_PACKAGES = "libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6"


def choose_gl_backend() -> str | None:
    if os.environ.get("MUJOCO_GL"):
        return os.environ["MUJOCO_GL"]
    for backend, library in (("egl", "EGL"), ("osmesa", "OSMesa")):
        if ctypes.util.find_library(library):
            os.environ["MUJOCO_GL"] = backend
            os.environ.setdefault("PYOPENGL_PLATFORM", backend)
            return backend
    return None
