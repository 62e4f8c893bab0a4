"""The human baseline's two clicks on the live image: the operation point (on the cloth), then
the direction; the plan keeps the camera frame it was made on. A click ray that is not two
triples of finite numbers is a bad message: logged, and the sender told."""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from typing import Any

import viser

from ..actions import ActionError, PixelAction
from ..engine import EngineBusy, TrialEngine
from ..policies import HUMAN
from ..reach import check_plan
from .control import BadMessage, ControlLock, Notify
from .trial_ops import ConsoleState
from .view import ImageLayout

log = logging.getLogger("mword.console")


class HumanClicks:
    """Turns clicks into the human's plan in `state`; reads the engine, never moves the robot."""

    def __init__(
        self,
        state: ConsoleState,
        lock: threading.RLock,
        engine: TrialEngine,
        control: ControlLock,
        layout: ImageLayout,
        notify: Notify,
        refresh: Callable[[], None],
    ) -> None:
        self.state, self.lock, self.engine, self.control = state, lock, engine, control
        self.layout, self.notify, self.refresh = layout, notify, refresh
        self.log: list[tuple[float, float]] = []  # (perf_counter at entry, seconds handling): bench

    def on_click(self, event: viser.SceneNodePointerEvent) -> None:
        started = time.perf_counter()
        try:
            ray = [tuple(event.ray_origin), tuple(event.ray_direction)]
            if not all(
                len(v) == 3 and all(isinstance(x, (int, float)) and math.isfinite(x) for x in v) for v in ray
            ):
                raise BadMessage(f"a click ray must be two triples of finite numbers, got {ray!r}")
            if not self.control.holds(event.client_id):
                raise ActionError("you are observing: press 'Take control' to act")
            if self.state.settings.actor != HUMAN:
                raise ActionError(
                    f"the actor is {self.state.settings.actor}: choose 'human' to click actions"
                )
            if self.engine.busy:
                raise EngineBusy("the robot is moving: clicks are ignored until the step ends")
            origin, direction = (tuple(float(x) for x in v) for v in ray)
            pixel = self.layout.ray_to_pixel(0, origin, direction)  # type: ignore[arg-type]  # 3 checked
            if pixel is None:
                raise ActionError("that click is off the image")
            self._handle_click(pixel)
        except BadMessage as error:
            log.warning("bad message from client %s: %s", event.client_id, error)
            self.notify(event.client, "Bad input", str(error), "red")
        except (ActionError, EngineBusy) as error:
            self.notify(event.client, "Click ignored", str(error), "yellow")
        finally:
            self.log.append((started, time.perf_counter() - started))
            self.refresh()

    def _handle_click(self, pixel: tuple[float, float]) -> None:
        engine = self.engine.snapshot()
        observation = engine.last
        with self.lock:
            state = self.state
            if state.pending is None:
                if observation is None or observation.result is None or engine.trial is None:
                    raise ActionError("no analysed frame yet: start a trial first")
                if not observation.result.mask[int(pixel[1]), int(pixel[0])]:
                    raise ActionError("the operation point must be on the cloth")
                state.pending, state.second, state.planned = pixel, None, None
            else:
                if observation is None:
                    raise ActionError("no analysed frame: start a trial first")
                state.planned = PixelAction.from_clicks(
                    state.pending, pixel, engine.config.stretch_px, frame_index=observation.frame.index
                )
                state.second, state.pending = pixel, None
                rig = self.engine.rig
                # checked now, so a push the guard refuses turns red before anyone presses Execute
                # (while the e-stop is engaged the guard refuses everything: that says nothing)
                state.plan_check = (
                    None
                    if rig.robot.estopped()
                    else check_plan(
                        state.planned,
                        observation.frame,
                        rig.table,
                        rig.robot.check_push,
                        engine.config.min_push_fraction,
                    )
                )

    def cancel(self, event: Any) -> None:
        with self.lock:
            self.state.clear_clicks()
