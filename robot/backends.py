"""Choosing a backend: the one place that opens the requested hardware, or falls back to the
simulated world with one line saying why when it is absent (docs/ARCHITECTURE.md, "Layers").

The factories are imported when chosen, so a machine without the Franka or RealSense libraries
still opens the simulated world.
"""

from __future__ import annotations

from collections.abc import Callable

from .protocols import DeviceUnavailable
from .rig import Rig, RigRequest


def open_rig(request: RigRequest = RigRequest(), notice: Callable[[str], None] = print) -> Rig:
    """The requested hardware, or the simulated world with one line saying why it is not there."""
    from .sim.rig import open_sim_rig

    if request.robot == "sim" and request.camera == "sim":
        return open_sim_rig()
    try:
        if request.robot == "franka":
            from .franka_rig import open_franka_rig

            return open_franka_rig(request, notice)
        from .recorded import open_recorded_rig

        return open_recorded_rig(request.camera)
    except DeviceUnavailable as error:
        notice(f"mword: {error} — falling back to the simulated world")
        return open_sim_rig()
