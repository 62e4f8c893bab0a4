"""What a page may ask of the console, and the frozen view it renders from.

The page parts (`pages`, `clicks`) never reach into the `Console`: they call `PageCommands` (each
takes the viser event that asked) and draw a `ConsoleSnapshot` taken under the console's lock, so
a page never shows half of one state and half of the next (docs/ARCHITECTURE.md, "The console").
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from ..actions import PixelAction
from ..engine import EngineSnapshot
from ..policies import HUMAN
from ..reach import PlanCheck, ReachMap
from .control import BadMessage

Handler = Callable[[Any], None]


class PageCommands(Protocol):
    def guard(self, handler: Handler, needs_control: bool = True, revert: Handler | None = None) -> Handler:
        """`handler` behind the control check and the error-to-notification wall."""
        ...

    def estop(self, event: Any) -> None: ...

    def release_estop(self, event: Any) -> None: ...

    def take_control(self, event: Any) -> None: ...

    def release_control(self, event: Any) -> None: ...

    def request_control(self, event: Any) -> None:
        """An observer asks the page with control to hand it over (told there, sticky)."""

    def start_trial(self, event: Any) -> None: ...

    def execute(self, event: Any) -> None: ...

    def cancel_clicks(self, event: Any) -> None: ...

    def done(self, event: Any) -> None:
        """The person ends the running trial (stop code `operator`)."""
        ...

    def study_next(self, event: Any, participant: str) -> None:
        """Start `participant`'s next trial of the study plan."""
        ...

    def layer_switched(self, event: Any) -> None:
        """An overlay checkbox changed: refused (and reverted) while a blind arm runs."""
        ...

    def capture(self, event: Any) -> None: ...

    def set_auto(self, event: Any) -> None: ...

    def pair_next(self, event: Any, order: str) -> None: ...

    def edit_setting(self, name: str, event: Any) -> None: ...

    def bad_input(self, client: Any, error: BadMessage) -> None:
        """A message no page of ours sends (a number of the wrong type): logged, the page told.
        Called on viser's event loop: it must not wait on the console's locks."""
        ...

    def click(self, event: Any) -> None:
        """A click on the live image (the human baseline's operation point or direction)."""
        ...


@dataclass(frozen=True)
class ConsoleSnapshot:
    """Everything a page shows, as it was at one instant."""

    engine: EngineSnapshot
    settings: dict[str, Any]
    actor: str
    pending: tuple[float, float] | None
    second: tuple[float, float] | None
    planned: PixelAction | None
    proposal: PixelAction | None
    auto_run: bool
    moving_since: float | None
    rows: tuple[str, ...]
    pair_table: str | None  # the finished arms of the pair shown, as a markdown table
    pair_arms: tuple[tuple[float, ...], ...]  # rC per step of each finished arm
    controller: int | None
    robot_state: str
    estopped: bool
    messages: dict[int, str]
    controller_name: str | None = None  # "participant B" where the controller gave one
    blind: bool = False  # a blind human arm: no mWORD layer on any page
    study: str | None = None  # the study trial being walked, as one line
    plan_check: PlanCheck | None = None  # what the guard makes of the human's plan
    pair_next: str | None = None  # "arm 2, mword": the pair's arm still to start, once one is done
    pair_done: bool = False  # both arms of the pair shown are in
    pair_actors: tuple[str, ...] = ()  # who acted in each finished arm
    pair_heights: tuple[tuple[float | None, ...], ...] = ()  # wrinkle height per step of each
    reach: ReachMap | None = None  # where the finger may press, on the image

    @property
    def plan(self) -> PixelAction | None:
        """What Execute would send: the human's clicks, or the policy's proposal."""
        return self.planned if self.actor == HUMAN else self.proposal
