"""The operator console: a viser page with the live top-down view, mWORD's overlay, the human's
two clicks, dispatch to the robot, the trial panel and the coverage plot.

The console only drives the `TrialEngine`; everything it records goes through the engine. Every
callback checks the client id against the controlling client (anyone may press the e-stop), and
every error becomes a notification for the client that caused it — the server keeps running.
Long actions run on one worker thread so the page (and the e-stop) stays responsive.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import cv2
import numpy as np
import viser
import viser.uplot

from perception import OverlayLayers, draw_overlay
from perception.errors import USER_ERRORS
from perception.overlay import draw_arrow
from robot.live import LiveCamera
from robot.protocols import DeviceUnavailable, RobotFault, TargetRefused

from .actions import ActionError, PixelAction
from robot.rig import Rig
from .engine import EngineBusy, StopRule, TrialConfig, TrialEngine
from .pairing import TrialPair
from .policies import HUMAN, Policy, PolicyContext, available_policies, make_policy

log = logging.getLogger("mword.console")
IMAGE_NODE = "/camera"
CAMERA_HEIGHT = 0.72  # viewer height above the unit-wide image: it then fills a typical window
PENDING, PLANNED, PROPOSED = (0, 255, 255), (0, 160, 255), (0, 0, 255)
EXPECTED_ERRORS = USER_ERRORS  # the CLI's catch list: one line for the user, never a traceback


def ray_to_pixel(
    origin: tuple[float, float, float], direction: tuple[float, float, float], width: int, height: int,
    render_w: float, render_h: float,
) -> tuple[float, float] | None:
    """Pixel under a click ray. The image node is rotated 180° about x (wxyz (0, 1, 0, 0)) so the
    image is upright seen from +z: node (x, y) = world (x, −y), and pixel (u, v) sits at node
    ((u/W − ½)·render_w, (v/H − ½)·render_h, 0)."""
    if abs(direction[2]) < 1e-9:
        return None
    t = -origin[2] / direction[2]
    if t <= 0:
        return None
    x, y = origin[0] + t * direction[0], -(origin[1] + t * direction[1])
    u, v = (x / render_w + 0.5) * width, (y / render_h + 0.5) * height
    return (u, v) if 0 <= u < width and 0 <= v < height else None


@dataclass
class Clicks:
    """The human baseline's click state: first click pending, then a planned action."""

    pending: tuple[float, float] | None = None
    planned: PixelAction | None = None

    def clear(self) -> None:
        self.pending, self.planned = None, None


@dataclass
class ConsoleState:
    controller: int | None = None
    mode: str = "mword"
    clicks: Clicks = field(default_factory=Clicks)
    proposal: PixelAction | None = None
    auto_run: bool = False
    message: str = "Start a trial to begin."


class Console:
    def __init__(self, backend: Rig, engine: TrialEngine, host: str, port: int, task: str, seed: int,
                 fps: float = 30.0, actor: str = "mword") -> None:
        self.backend, self.engine = backend, engine
        self.live: LiveCamera = engine.camera  # type: ignore[assignment]
        self.state = ConsoleState(mode=actor)
        self.lock = threading.RLock()
        self.worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="console-action")
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.fps = fps
        self.policies = available_policies()
        intrinsics = self.live.intrinsics
        self.width, self.height = intrinsics.width, intrinsics.height
        self.render_w, self.render_h = 1.0, self.height / self.width
        self.frames_sent = 0
        self.click_log: list[tuple[float, float]] = []  # (perf_counter at entry, seconds handling): bench
        self._layer_cache: tuple[tuple, np.ndarray, np.ndarray] | None = None
        self.pair: TrialPair | None = None
        self._policy_cache: tuple[tuple[str, Path | None], Policy] | None = None
        self._build_scene()
        self._build_gui(task, seed)
        self._update_proposal()
        self._running = True
        self._frame_thread = threading.Thread(target=self._frame_loop, name="console-frames", daemon=True)
        self._frame_thread.start()

    # --- scene -----------------------------------------------------------------------------
    def _build_scene(self) -> None:
        blank = np.zeros((self.height, self.width, 3), np.uint8)
        self.image = self.server.scene.add_image(
            IMAGE_NODE, blank, self.render_w, self.render_h, format="jpeg", jpeg_quality=80,
            wxyz=(0.0, 1.0, 0.0, 0.0), cast_shadow=False, receive_shadow=False,
        )
        self.image.on_click(self._on_image_click)
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(self._on_disconnect)

    def _top_down(self, client: viser.ClientHandle) -> None:
        with client.atomic():
            client.camera.up_direction = (0.0, 1.0, 0.0)
            client.camera.position = (0.0, 0.0, CAMERA_HEIGHT)
            client.camera.look_at = (0.0, 0.0, 0.0)

    def _on_connect(self, client: viser.ClientHandle) -> None:
        self._top_down(client)
        self._refresh_status()

    def _on_disconnect(self, client: viser.ClientHandle) -> None:
        with self.lock:
            if self.state.controller == client.client_id:
                self.state.controller = None
        self._refresh_status()

    # --- gui -------------------------------------------------------------------------------
    def _build_gui(self, task: str, seed: int) -> None:
        gui = self.server.gui
        gui.configure_theme(control_width="large", dark_mode=False, show_logo=False)
        self.estop = gui.add_button("E-STOP", color="red", icon=None, hint="Stop robot motion now (anyone)")
        self.estop.on_click(lambda event: self._estop(event))
        self.status = gui.add_markdown("")
        with gui.add_folder("Control"):
            self.take = gui.add_button("Take control")
            self.take.on_click(self._guarded(self._take_control, needs_control=False))
            self.release = gui.add_button("Release control")
            self.release.on_click(self._guarded(self._release_control))
            self.reset_view = gui.add_button("Reset view")
            self.reset_view.on_click(lambda event: event.client and self._top_down(event.client))
        with gui.add_folder("Trial"):
            self.mode = gui.add_dropdown("Actor", [HUMAN, *self.policies], initial_value=self.state.mode)
            self.mode.on_update(self._guarded(self._set_mode, revert=lambda: setattr(self.mode, "value", self.state.mode)))
            self.task = gui.add_dropdown("Task", ["easy", "hard"], initial_value=task, visible=self.engine.rig.tasks is not None)
            self.seed = gui.add_number("Seed", seed, min=0, step=1, visible=self.engine.rig.tasks is not None)
            config = self.engine.config
            self.stretch = gui.add_number("Stretch (px)", config.stretch_px, min=10.0, max=400.0, step=5.0,
                                          hint="Fixed push distance shared by the human and mWORD")
            self.max_steps = gui.add_number("Max steps", config.stop.max_steps, min=1,
                                            max=max(50, config.stop.max_steps), step=1)
            self.target_rc = gui.add_number("Stop at rC >", config.stop.target_relative_coverage, min=0.5, max=1.0,
                                            step=0.005)
            self.capture = gui.add_button("Capture flat reference", visible=self.engine.rig.tasks is None)
            self.capture.on_click(self._guarded(self._capture_reference))
            self.start = gui.add_button("Start trial (reset / crumple)")
            self.start.on_click(self._guarded(self._start_trial))
            self.execute = gui.add_button("Execute", color="green")
            self.execute.on_click(self._guarded(self._execute))
            self.cancel = gui.add_button("Cancel clicks")
            self.cancel.on_click(self._guarded(self._cancel))
            self.auto = gui.add_checkbox("Auto-run policy", False)
            self.auto.on_update(self._guarded(self._set_auto, revert=lambda: setattr(self.auto, "value", self.state.auto_run)))
            self.clear_estop = gui.add_button("Release e-stop / recover")
            self.clear_estop.on_click(self._guarded(self._release_estop))
        with gui.add_folder("Side by side"):
            orders = [f"{HUMAN} → {name}" for name in self.policies] + [f"{name} → {HUMAN}" for name in self.policies]
            self.pair_order = gui.add_dropdown("Order", orders, initial_value=f"{HUMAN} → mword")
            self.pair_button = gui.add_button("Start pair / next arm")
            self.pair_button.on_click(self._guarded(self._pair_next))
            self.pair_table = gui.add_markdown("_Two arms on the same task and seed, each from the same initial "
                                               "state. Each arm ends at the stop rule or when you press the button._")
        with gui.add_folder("Overlay"):
            self.layer_boxes = {
                name: gui.add_checkbox(label, True)
                for name, label in [("arrows", "mWORD arrows"), ("heatmap", "Heatmap"), ("com", "Centre of mass"),
                                    ("center_block", "Centre block"), ("action", "Proposal / plan")]
            }
        self.plot = gui.add_uplot(
            (np.zeros(1), np.zeros(1), np.full(1, np.nan), np.full(1, np.nan)),
            (viser.uplot.Series(label="step"), viser.uplot.Series(label="this trial", stroke="blue", width=2),
             viser.uplot.Series(label="pair arm 1", stroke="orange", width=2, dash=(6.0, 4.0)),
             viser.uplot.Series(label="pair arm 2", stroke="green", width=2, dash=(6.0, 4.0))),
            title="Relative coverage per step", aspect=1.6,
            scales={"x": viser.uplot.Scale(auto=False, range=(0, 8)), "y": viser.uplot.Scale(auto=False, range=(0, 1.05))},
        )

    def _guarded(self, handler: Callable[[Any], None], needs_control: bool = True,
                 revert: Callable[[], None] | None = None) -> Callable[[Any], None]:
        """Wrap a GUI callback: control check, then any expected error → notification."""

        def callback(event: Any) -> None:
            client = event.client
            try:
                if needs_control and not self._has_control(event.client_id):
                    if revert is not None:
                        revert()
                    raise ActionError("you are observing: press 'Take control' to act")
                handler(event)
            except EXPECTED_ERRORS as error:
                self._notify(client, "Not done", str(error), "red")
            except Exception as error:  # the server must not die on a bad click
                log.exception("console callback failed")
                self._notify(client, "Unexpected error", f"{type(error).__name__}: {error}", "red")
            self._refresh_status()

        return callback

    def _notify(self, client: viser.ClientHandle | None, title: str, body: str, color: str = "blue") -> None:
        if client is not None:
            client.add_notification(title, body, auto_close_seconds=6.0, color=color)  # type: ignore[arg-type]
        with self.lock:
            self.state.message = f"{title}: {body}"

    def _has_control(self, client_id: int | None) -> bool:
        with self.lock:
            return client_id is not None and self.state.controller == client_id

    # --- callbacks ----------------------------------------------------------------------------
    def _estop(self, event: Any) -> None:
        self.backend.robot.stop()
        with self.lock:
            self.state.auto_run = False
        self.auto.value = False
        self._notify(event.client, "E-STOP", "Robot stopped. Release the e-stop to continue.", "red")
        self._refresh_status()

    def _release_estop(self, event: Any) -> None:
        self.backend.robot.reset_stop()
        self._notify(event.client, "E-stop released", "The robot accepts pushes again.")

    def _take_control(self, event: Any) -> None:
        with self.lock:
            holder = self.state.controller
            if holder is not None and holder != event.client_id:
                raise ActionError(f"client {holder} holds control; ask them to release it")
            self.state.controller = event.client_id
        self._notify(event.client, "Control", "You control the console.", "green")

    def _release_control(self, event: Any) -> None:
        with self.lock:
            self.state.controller = None
            self.state.clicks.clear()

    def _set_mode(self, event: Any) -> None:
        with self.lock:
            self.state.mode = self.mode.value
            self.state.clicks.clear()
            self._update_proposal()

    def _set_auto(self, event: Any) -> None:
        with self.lock:
            self.state.auto_run = bool(self.auto.value)
        if self.state.auto_run:
            self._submit(self._auto_run, event.client)

    def _cancel(self, event: Any) -> None:
        with self.lock:
            self.state.clicks.clear()

    def _capture_reference(self, event: Any) -> None:
        self._submit(lambda: self._report(f"flat reference coverage {self.engine.capture_reference():.4f}"), event.client)

    def _trial_config(self) -> TrialConfig:
        """The panel's stretch distance and stop rule; read at trial start so a trial keeps one."""
        mword = self.engine.config.mword
        stretch = dataclasses.replace(mword.stretch, fixed_px=float(self.stretch.value))
        return dataclasses.replace(self.engine.config, mword=dataclasses.replace(mword, stretch=stretch),
                                   stop=StopRule(float(self.target_rc.value), int(self.max_steps.value)))

    def _start_trial(self, event: Any) -> None:
        mode, task, seed = self.state.mode, self.task.value, int(self.seed.value)
        if self.engine.busy:
            raise EngineBusy("the robot is moving: wait for the current step to finish")
        self.engine.config = self._trial_config()

        def start() -> None:
            self.engine.start_trial(mode, task if self.engine.rig.tasks else None, seed if self.engine.rig.tasks else None)
            with self.lock:
                self.state.clicks.clear()
                self._update_proposal()
            self._report(f"trial started: {mode}" + (f", {task} seed {seed}" if self.engine.rig.tasks else ""))

        self._submit(start, event.client)

    def _execute(self, event: Any) -> None:
        with self.lock:
            action = self.state.clicks.planned if self.state.mode == HUMAN else self.state.proposal
        if action is None:
            raise ActionError("nothing to execute: click the operation point, then the direction"
                              if self.state.mode == HUMAN else "no proposal yet: start a trial")
        if self.engine.busy:
            raise EngineBusy("the robot is moving: wait for the current step to finish")
        self._submit(lambda: self._step(action), event.client)

    def _on_image_click(self, event: viser.SceneNodePointerEvent) -> None:
        started = time.perf_counter()
        try:
            if not self._has_control(event.client_id):
                raise ActionError("you are observing: press 'Take control' to act")
            if self.state.mode != HUMAN:
                raise ActionError(f"the actor is {self.state.mode}: choose 'human' to click actions")
            if self.engine.busy:
                raise EngineBusy("the robot is moving: clicks are ignored until the step ends")
            pixel = ray_to_pixel(event.ray_origin, event.ray_direction, self.width, self.height,
                                 self.render_w, self.render_h)
            if pixel is None:
                raise ActionError("that click is off the image")
            self._handle_click(pixel)
        except EXPECTED_ERRORS as error:
            self._notify(event.client, "Click ignored", str(error), "yellow")
        finally:
            self.click_log.append((started, time.perf_counter() - started))
            self._refresh_status()

    def _handle_click(self, pixel: tuple[float, float]) -> None:
        with self.lock:
            clicks = self.state.clicks
            if clicks.pending is None:
                observation = self.engine.last
                if observation is None or observation.result is None:
                    raise ActionError("no analysed frame yet: start a trial first")
                u, v = int(pixel[0]), int(pixel[1])
                if not observation.result.mask[v, u]:
                    raise ActionError("the operation point must be on the cloth")
                clicks.pending, clicks.planned = pixel, None
            else:
                clicks.planned = PixelAction.from_clicks(clicks.pending, pixel, self.engine.config.stretch_px)
                clicks.pending = None

    # --- work on the action thread ------------------------------------------------------------
    def _submit(self, work: Callable[[], None], client: viser.ClientHandle | None) -> None:
        def run() -> None:
            try:
                work()
            except EXPECTED_ERRORS as error:
                self._notify(client, "Not done", str(error), "red")
            except Exception as error:
                log.exception("console action failed")
                self._notify(client, "Unexpected error", f"{type(error).__name__}: {error}", "red")
            self._refresh_status()

        self.worker.submit(run)

    def _step(self, action: PixelAction) -> None:
        record = self.engine.execute(action)
        with self.lock:
            self.state.clicks.clear()
            self._update_proposal()
        assert record.action is not None
        metres = record.action["metres"]
        shortened = (f" (push shortened to {metres['distance'] * 100:.1f} of {metres['requested_distance'] * 100:.1f} cm"
                     " to stay in reach)" if metres["distance"] < metres["requested_distance"] else "")
        self._report(f"step {record.step}: coverage {record.coverage:.4f}{shortened}")

    def _auto_run(self) -> None:
        policy = self._policy()
        reason = self.engine.run_policy(
            policy, should_continue=lambda: self.state.auto_run,
            on_step=lambda record: (self._update_proposal(), self._refresh_status()),
        )
        with self.lock:
            self.state.auto_run = False
        self.auto.value = False
        self._update_proposal()
        self._report(f"auto-run ended: {reason}")

    def _update_proposal(self) -> None:
        with self.lock:
            self.state.proposal = None
            if self.state.mode == HUMAN or self.engine.last is None or self.engine.last.result is None:
                return
            try:
                self.state.proposal = self.engine.propose(self._policy())
            except ActionError as error:
                self.state.message = str(error)

    def _policy(self) -> Policy:
        """The chosen policy for the running trial, built once per trial and actor (a random
        policy keeps its generator, seeded by the trial's seed)."""
        trial = self.engine.trial
        key = (self.state.mode, trial.folder if trial is not None else None)
        if self._policy_cache is None or self._policy_cache[0] != key:
            seed = trial.seed if trial is not None and trial.seed is not None else 0
            context = PolicyContext(self.engine.config.mword, seed, self.backend)
            self._policy_cache = (key, make_policy(self.state.mode, context))
        return self._policy_cache[1]

    def _report(self, message: str) -> None:
        with self.lock:
            self.state.message = message

    # --- display ------------------------------------------------------------------------------
    def _refresh_status(self) -> None:
        trial = self.engine.trial
        reference = self.engine.reference_coverage
        lines = [
            f"**Robot:** {self.backend.robot.state()} · **Backend:** {self.backend.name}",
            f"**Control:** {'client ' + str(self.state.controller) if self.state.controller is not None else 'nobody'}"
            f" · **Actor:** {self.state.mode}",
            f"**Flat reference:** {reference:.4f}" if reference else "**Flat reference:** not captured",
        ]
        if trial is not None and trial.coverages:
            relative = self.engine.relative(trial.coverages[-1])
            lines.append(f"**Step:** {trial.steps} · **Coverage:** {trial.coverages[-1]:.4f}"
                         + (f" · **rC:** {relative:.3f}" if relative else ""))
            if trial.stop_reason:
                lines.append(f"**Stopped:** {trial.stop_reason}")
            self.plot.data = self._plot_series([self.engine.relative(c) or 0.0 for c in trial.coverages])
        lines.append(f"_{self.state.message}_")
        self.status.content = "  \n".join(lines)

    def _mword_layer(self, observation: Any, layers: OverlayLayers) -> tuple[np.ndarray, np.ndarray]:
        """mWORD's drawing for one observation and the mask of the pixels it touches, cached:
        per frame only those pixels are copied over the live image (cheap), instead of redrawing
        the heatmap and 144 arrows 30 times a second."""
        key = (id(observation), layers)
        if self._layer_cache is None or self._layer_cache[0] != key:
            base = observation.frame.image
            drawn = draw_overlay(base, observation.result, layers)
            mask = np.any(drawn != base, axis=2).astype(np.uint8)
            self._layer_cache = (key, drawn, mask)
        return self._layer_cache[1], self._layer_cache[2]

    def overlay_key(self) -> tuple:
        with self.lock:
            clicks, proposal = self.state.clicks, self.state.proposal
            return (id(self.engine.last), tuple(box.value for box in self.layer_boxes.values()), self.state.mode,
                    clicks.pending, clicks.planned, proposal, self.engine.busy)

    def _plot_series(self, current: list[float]) -> tuple[np.ndarray, ...]:
        arms = [arm.relative for arm in (self.pair.arms if self.pair else [])][:2]
        length = max([len(current), *[len(a) for a in arms]])

        def padded(values: list[float]) -> np.ndarray:
            return np.array(values + [np.nan] * (length - len(values)), float)

        return (np.arange(length, dtype=float), padded(current), *[padded(a) for a in arms],
                *[np.full(length, np.nan)] * (2 - len(arms)))

    def _pair_next(self, event: Any) -> None:
        if self.engine.busy:
            raise EngineBusy("the robot is moving: wait for the current step to finish")
        self.engine.config = self._trial_config()
        if self.pair is None or self.pair.done:
            first, second = (part.strip() for part in self.pair_order.value.split("→"))
            tasks = self.engine.rig.tasks is not None
            self.pair = TrialPair(self.engine, self.task.value if tasks else None,
                                  int(self.seed.value) if tasks else None, (first, second))

        def advance() -> None:
            pair = self.pair
            actor = pair.next_arm()
            if actor is not None:
                with self.lock:
                    self.state.mode = actor
                    self.state.clicks.clear()
                self.mode.value = actor
                self._update_proposal()
                self._report(f"pair arm {len(pair.arms) + 1}: {actor} on the same initial state")
            else:
                self._report("pair finished: both arms shown in the table and the plot")
            if pair.arms:
                self.pair_table.content = pair.table_markdown()

        self._submit(advance, event.client)

    def compose(self, image: np.ndarray) -> np.ndarray:
        """The frame with the toggled mWORD layers, the pending click and the planned arrow.

        While the robot moves the last analysis describes a cloth that no longer exists, so only
        the raw frame is shown until the new observation arrives.
        """
        flags = {name: box.value for name, box in self.layer_boxes.items()}
        observation = self.engine.last
        out = image.copy()
        analysed = observation is not None and observation.result is not None and not self.engine.busy
        if analysed and any(flags[name] for name in ("heatmap", "arrows", "com", "center_block")):
            layers = OverlayLayers(heatmap=flags["heatmap"], arrows=flags["arrows"], com=flags["com"],
                                   center_block=flags["center_block"], action=False)
            drawn, mask = self._mword_layer(observation, layers)
            cv2.copyTo(drawn, mask, out)
        with self.lock:
            pending, planned, proposal = self.state.clicks.pending, self.state.clicks.planned, self.state.proposal
        if flags["action"] and analysed and self.state.mode != HUMAN and proposal is not None:
            draw_arrow(out, proposal.start, proposal.end, PROPOSED, 3)
            cv2.circle(out, (int(proposal.start[0]), int(proposal.start[1])), 8, PROPOSED, -1, cv2.LINE_AA)
        if pending is not None:
            cv2.circle(out, (int(pending[0]), int(pending[1])), 9, PENDING, 3, cv2.LINE_AA)
        if planned is not None:
            draw_arrow(out, planned.start, planned.end, PLANNED, 3)
        return out

    def _frame_loop(self) -> None:
        """Send a frame when the picture or what is drawn on it changed (viser would drop an
        identical image anyway; skipping it here saves the drawing and the JPEG encode)."""
        last_image: np.ndarray | None = None
        last_key: tuple | None = None
        while self._running:
            began = time.monotonic()
            try:
                frame = self.live.latest()
            except DeviceUnavailable as error:
                self._report(str(error))
                time.sleep(0.5)
                continue
            if frame is not None:
                key = self.overlay_key()
                if key != last_key or last_image is None or not np.array_equal(frame.image, last_image):
                    try:
                        self.image.image = cv2.cvtColor(self.compose(frame.image), cv2.COLOR_BGR2RGB)
                        self.frames_sent += 1
                        last_image, last_key = frame.image, key
                    except Exception:  # one bad frame must not end the live view
                        log.exception("could not draw a frame")
            time.sleep(max(0.0, 1.0 / self.fps - (time.monotonic() - began)))

    def stop(self) -> None:
        self._running = False
        self._frame_thread.join(timeout=5)
        self.worker.shutdown(wait=True, cancel_futures=True)
        self.server.stop()
