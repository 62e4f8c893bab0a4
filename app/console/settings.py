"""The trial settings the controller sets and every page shows: the committed values live here,
not in any page's widgets, and every edit is checked before it is committed.

viser applies a GUI update to its own copy of the value before our callback runs, casting it
(a number sent for a dropdown becomes a string) and without enforcing min/max; so each edit is
validated here, and refused edits are reverted on the page from these values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

from robot.tasks import TASKS

from ..study import LABEL
from .control import BadMessage


@dataclass
class TrialSettings:
    """`participant` names who acts (recorded, and named on every page instead of "client N");
    `assisted` lets a human see mWORD's layers (the `human-assisted` condition; a human is blind
    otherwise); `cloth` and `replicate` label a trial on hardware, where no seed names the state."""

    actor: str
    task: str
    seed: int
    stretch_cm: float  # the push distance on the cloth, shared by the human and every policy
    max_steps: int
    target_rc: float
    participant: str = ""
    assisted: bool = False
    cloth: str = ""
    replicate: int = 1

    def set(self, name: str, value: Any, actors: tuple[str, ...]) -> None:
        """Validate one edit and commit it; raises BadMessage naming the field."""
        setattr(self, name, _check(name, value, actors))

    def values(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


LIMITS = {
    "seed": (0, 2**31 - 1),
    "stretch_cm": (0.5, 50.0),
    "max_steps": (1, 10_000),
    "target_rc": (0.5, 1.0),
    "replicate": (1, 10_000),
}


NUMBERS = tuple(LIMITS)
WHOLE = ("seed", "max_steps", "replicate")


def check_sent(name: str, value: Any) -> None:
    """A number setting as the page sent it, before viser's cast (see `control.check_before_cast`):
    a JSON integer for the whole-number settings, a JSON number for the others; never `true`,
    never a string, whatever they would cast to."""
    whole = name in WHOLE
    if isinstance(value, bool) or not isinstance(value, int if whole else (int, float)):
        raise BadMessage(f"{name} must be {'a whole number' if whole else 'a number'}, not {value!r}")


def _check(name: str, value: Any, actors: tuple[str, ...]) -> Any:
    if name in ("participant", "cloth"):
        if not isinstance(value, str) or (value.strip() and not LABEL.fullmatch(value.strip())):
            raise BadMessage(
                f"{name} must be a label (letters, digits, '_', '.', '-', at most 32), not {value!r}"
            )
        return value.strip()
    if name == "assisted":
        if not isinstance(value, bool):
            raise BadMessage(f"assisted must be true or false, not {value!r}")
        return value
    if name in ("actor", "task"):
        options = actors if name == "actor" else TASKS
        if not isinstance(value, str) or value not in options:
            raise BadMessage(f"{name} must be one of {', '.join(options)}, not {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise BadMessage(f"{name} must be a finite number, not {value!r}")
    low, high = LIMITS[name]
    if not low <= value <= high:
        raise BadMessage(f"{name} must be between {low} and {high}, not {value}")
    if name in WHOLE:
        if value != int(value):
            raise BadMessage(f"{name} must be a whole number, not {value}")
        return int(value)
    return float(value)
