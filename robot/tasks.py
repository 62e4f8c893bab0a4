"""The thesis's two tasks: their names, shared by the simulated world's builder, the console, the
bench and the labels of real-robot sessions (one owner, so a task cannot be offered that the world
cannot build). On hardware the operator re-creates the cloth and labels it with one of these."""

from __future__ import annotations

from typing import Literal

TaskName = Literal["easy", "hard"]
TASKS: tuple[TaskName, ...] = ("easy", "hard")  # wrinkles only; a corner folded over, then wrinkles
