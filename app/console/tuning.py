"""The tuning panel: perception settings tuned on the live frame, saved and loaded as profiles.

A new rig, light or cloth needs mWORD re-tuned (the thesis's first limitation). Between trials the
controller sets the segmentation (automatic, or HSV bounds with the mask drawn over the frame), the
block grid and the Gabor bank (λ, σ, orientations) and sees the mask and heatmap of the current
frame follow; Save writes the tuned `MwordConfig` as a profile (app/profiles.py) that
`--mword-config` loads, Load reads one back. The console's next trial runs what is tuned: it is the
engine's default config, and the session header records it with the profile's name (None once the
settings were changed after the last save or load: they are then no profile's). Observers see the
panel read-only; nothing here changes while a trial runs.

The preview keeps up with a dragged slider by coalescing: an edit only replaces the wanted config,
and one thread (never viser's event thread) analyses the newest frame with the newest config, so a
burst of slider events costs one analysis (docs/ARCHITECTURE.md, "The console").
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import viser

from perception import MwordConfig, analyze
from perception.errors import USER_ERRORS, PerceptionError
from perception.gabor import MAX_ORIENTATIONS
from perception.mword import MAX_GRID
from perception.overlay import heatmap_image
from perception.segmentation import HsvBounds
from robot.live import LiveCamera
from robot.protocols import DeviceUnavailable

from ..actions import ActionError
from ..engine import TrialEngine
from ..profiles import Profile, load_profile, profile_names, profile_path, save_profile
from .control import BadMessage, ControlLock, check_before_cast

log = logging.getLogger("mword.console")

SEGMENTATIONS = ("auto", "hsv")
DEFAULT_HSV = HsvBounds((0, 60, 40), (179, 255, 255))  # any saturated cloth: where HSV tuning starts
PREVIEW_WIDTH = 480  # px: enough to judge a mask; small enough to encode for every page in a few ms
FRAME_REFRESH_S = 1.0  # a new camera frame (the cloth moved) is previewed at most this often
MASK_OUTLINE = (255, 0, 255)  # BGR magenta: the outline of the cloth as segmented
TABLE_SHADE = 0.35  # what is not cloth is drawn this bright


@dataclass(frozen=True)
class Slider:
    label: str
    low: float
    high: float
    step: float


SLIDERS: dict[str, Slider] = {
    "h_lo": Slider("H lo", 0, 179, 1),
    "h_hi": Slider("H hi", 0, 179, 1),
    "s_lo": Slider("S lo", 0, 255, 1),
    "s_hi": Slider("S hi", 0, 255, 1),
    "v_lo": Slider("V lo", 0, 255, 1),
    "v_hi": Slider("V hi", 0, 255, 1),
    "rows": Slider("Grid rows", 3, MAX_GRID, 1),
    "cols": Slider("Grid cols", 3, MAX_GRID, 1),
    "wavelength": Slider("Gabor λ (px)", 4.0, 80.0, 0.5),
    "sigma": Slider("Gabor σ (px)", 1.0, 30.0, 0.5),
    "orientations": Slider("Orientations", 2, MAX_ORIENTATIONS, 1),
}
HSV_SLIDERS = ("h_lo", "h_hi", "s_lo", "s_hi", "v_lo", "v_hi")
INTEGERS = frozenset(HSV_SLIDERS + ("rows", "cols", "orientations"))
PARAMETERS = ("segmentation", *SLIDERS)


def values_of(config: MwordConfig, hsv: HsvBounds) -> dict[str, Any]:
    """What each of the panel's inputs shows for `config` (`hsv`: the bounds the HSV sliders keep
    while the segmentation is automatic)."""
    bounds = config.hsv or hsv
    (h_lo, s_lo, v_lo), (h_hi, s_hi, v_hi) = bounds.lo, bounds.hi
    return {
        "segmentation": "auto" if config.hsv is None else "hsv",
        "h_lo": h_lo,
        "h_hi": h_hi,
        "s_lo": s_lo,
        "s_hi": s_hi,
        "v_lo": v_lo,
        "v_hi": v_hi,
        "rows": config.grid[0],
        "cols": config.grid[1],
        "wavelength": config.gabor.wavelength,
        "sigma": config.gabor.sigma,
        "orientations": config.gabor.orientations,
    }


def checked(name: str, value: Any) -> Any:
    """A page's value for input `name`, or BadMessage naming what was wrong."""
    if name == "segmentation":
        if value not in SEGMENTATIONS:
            raise BadMessage(f"segmentation must be one of {', '.join(SEGMENTATIONS)}, not {value!r}")
        return value
    slider = SLIDERS.get(name)
    if slider is None:
        raise BadMessage(f"{name!r} is not a tuning parameter")
    if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
        raise BadMessage(f"{slider.label} must be a number, not {value!r}")
    if name in INTEGERS and value != int(value):
        raise BadMessage(f"{slider.label} must be a whole number, not {value!r}")
    if not slider.low <= value <= slider.high:
        raise BadMessage(f"{slider.label} must be {slider.low:g} to {slider.high:g}, not {value!r}")
    return int(value) if name in INTEGERS else float(value)


def with_value(config: MwordConfig, hsv: HsvBounds, name: str, value: Any) -> tuple[MwordConfig, HsvBounds]:
    """`config` with one input changed, and the HSV bounds the sliders now hold. A value the
    config refuses (S lo above S hi, say) raises PerceptionError with the config's own line."""
    value = checked(name, value)
    replace = dataclasses.replace
    if name in HSV_SLIDERS:
        values = values_of(config, hsv) | {name: value}
        hsv = HsvBounds(
            (values["h_lo"], values["s_lo"], values["v_lo"]), (values["h_hi"], values["s_hi"], values["v_hi"])
        )
        return (replace(config, hsv=hsv) if config.hsv is not None else config), hsv
    if name == "segmentation":
        return replace(config, hsv=hsv if value == "hsv" else None), hsv
    if name in ("rows", "cols"):
        rows, cols = config.grid
        grid = (value, cols) if name == "rows" else (rows, value)
        return replace(config, grid=grid), hsv
    return replace(config, gabor=replace(config.gabor, **{name: value})), hsv


class Tuner:
    """The tuned config and who may change it: the controller, between trials. Each change becomes
    the engine's default config at once (what the console's next trial starts from)."""

    def __init__(
        self,
        engine: TrialEngine,
        control: ControlLock,
        profiles: Path,
        stretch_cm: Callable[[], float],
        set_stretch_cm: Callable[[float], None],
    ) -> None:
        self.engine, self.control, self.profiles = engine, control, Path(profiles)
        self._stretch_cm, self._set_stretch_cm = stretch_cm, set_stretch_cm
        self._lock = threading.Lock()
        default = engine.default_config
        self.config: MwordConfig = default.mword
        self.hsv = default.mword.hsv or DEFAULT_HSV
        self.profile: str | None = default.profile
        self.edited = False
        self.on_change: list[Callable[[MwordConfig], None]] = []

    def refusal(self, client_id: int | None) -> str | None:
        """Why `client_id` may not tune now, or None."""
        if not self.control.holds(client_id):
            return "you are observing: press 'Take control' to tune"
        trial = self.engine.trial
        if trial is not None and trial.stop is None:
            return "a trial is running: tune between trials (Done ends it)"
        if self.engine.busy:
            return f"the console is busy ({self.engine.gate.what}): tune when it is done"
        return None

    def _allowed(self, client_id: int | None) -> None:
        why = self.refusal(client_id)
        if why is not None:
            raise ActionError(why)

    def values(self) -> dict[str, Any]:
        with self._lock:
            return values_of(self.config, self.hsv)

    def set(self, client_id: int | None, name: str, value: Any) -> None:
        self._allowed(client_id)
        with self._lock:
            config, hsv = with_value(self.config, self.hsv, name, value)
            if config == self.config and hsv == self.hsv:
                return
            self.config, self.hsv = config, hsv
            self.edited = True
            self._apply()

    def save(self, client_id: int | None, name: str) -> Profile:
        """Save what is tuned, with the console's stretch, as profile `name`."""
        self._allowed(client_id)
        name = name.strip()
        profile_path(name, self.profiles)  # a bad name is refused before anything is touched
        with self._lock:
            stretch = dataclasses.replace(self.config.stretch, fixed_m=round(self._stretch_cm() / 100, 4))
            profile = save_profile(name, dataclasses.replace(self.config, stretch=stretch), self.profiles)
            self.config, self.profile, self.edited = profile.mword, profile.name, False
            self._apply()
        return profile

    def load(self, client_id: int | None, name: str) -> Profile:
        """Tune from profile `name`; its stretch becomes the console's."""
        self._allowed(client_id)
        profile = load_profile(profile_path(name, self.profiles))
        with self._lock:
            self.config, self.profile, self.edited = profile.mword, profile.name, False
            self.hsv = profile.mword.hsv or self.hsv
            self._apply()
        if profile.mword.stretch.fixed_m is not None:
            self._set_stretch_cm(round(profile.mword.stretch.fixed_m * 100, 2))
        return profile

    def names(self) -> list[str]:
        return profile_names(self.profiles)

    def describe(self) -> str:
        with self._lock:
            if self.profile is None:
                return "no profile (defaults or unsaved settings)"
            return f"profile **{self.profile}**" + (" — changed since, unsaved" if self.edited else "")

    def _apply(self) -> None:
        """The tuned config becomes the engine's default (a running trial keeps its own); the
        profile's name goes with it only while it is still that profile's."""
        default = self.engine.default_config
        self.engine.default_config = dataclasses.replace(
            default, mword=self.config, profile=None if self.edited else self.profile
        )
        for hook in self.on_change:
            hook(self.config)


@dataclass(frozen=True)
class PreviewImage:
    """One preview: the picture (RGB, `PREVIEW_WIDTH` wide) and a line about it."""

    image: np.ndarray
    line: str
    config: MwordConfig
    seconds: float = 0.0  # how long analysing and drawing it took


def draw_preview(image_bgr: np.ndarray, config: MwordConfig) -> PreviewImage:
    """The frame shrunk to the preview's width with the cloth mask tinted and outlined and the
    heatmap of the block magnitudes over it (the same scale as the live view's heatmap)."""
    height, width = image_bgr.shape[:2]
    size = (PREVIEW_WIDTH, max(1, round(height * PREVIEW_WIDTH / width)))
    small = cv2.resize(image_bgr, size, interpolation=cv2.INTER_AREA)
    try:
        result = analyze(image_bgr, config)
    except PerceptionError as error:
        cv2.putText(
            small, "no analysis with these settings", (10, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 255), 2
        )
        return PreviewImage(cv2.cvtColor(small, cv2.COLOR_BGR2RGB), str(error), config)
    mask = cv2.resize(result.mask.view(np.uint8), size, interpolation=cv2.INTER_NEAREST)
    # the heatmap drawn straight at the preview's size (its blocks only need the magnitudes)
    colour, alpha = heatmap_image(dataclasses.replace(result, image_size=(size[1], size[0])))
    alpha *= mask
    out = cv2.convertScaleAbs(small, alpha=TABLE_SHADE)  # the table dimmed, so the cloth as
    cv2.copyTo(small, mask, out)  # segmented stands out on any fabric
    out = cv2.blendLinear(colour, out, alpha, 1.0 - alpha)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    cv2.drawContours(out, contours, -1, MASK_OUTLINE, 2, cv2.LINE_AA)
    rows, cols = result.grid
    for r in range(1, rows):
        y = round(r * size[1] / rows)
        cv2.line(out, (0, y), (size[0] - 1, y), (90, 90, 90), 1)
    for c in range(1, cols):
        x = round(c * size[0] / cols)
        cv2.line(out, (x, 0), (x, size[1] - 1), (90, 90, 90), 1)
    peak = float(result.magnitude.max())
    line = f"coverage {result.coverage:.3f} · centre block {result.center_block} · peak magnitude {peak:.2f}"
    return PreviewImage(cv2.cvtColor(out, cv2.COLOR_BGR2RGB), line, config)


class Preview:
    """Latest-only preview on its own thread: `want` replaces the wanted config (never queues);
    the thread draws the newest frame with it and hands the picture to `publish`. A new camera
    frame is drawn again at most every `FRAME_REFRESH_S`."""

    def __init__(
        self,
        frame: Callable[[], np.ndarray | None],
        publish: Callable[[PreviewImage], None],
        config: MwordConfig,
    ) -> None:
        self._frame, self._publish = frame, publish
        self._lock = threading.Lock()
        self._wanted = config
        self._event = threading.Event()
        self._running = True
        self._thread = threading.Thread(target=self._run, name="console-tuning", daemon=True)
        self._thread.start()
        self._event.set()

    def want(self, config: MwordConfig) -> None:
        with self._lock:
            self._wanted = config
        self._event.set()

    def _run(self) -> None:
        # what was drawn last; the frame is held, so compared by identity it cannot be a later one
        last: tuple[MwordConfig | None, np.ndarray | None] = (None, None)
        while self._running:
            self._event.wait(timeout=FRAME_REFRESH_S)
            self._event.clear()
            if not self._running:
                return
            with self._lock:
                config = self._wanted
            image = self._frame()
            if image is None or (last[0] == config and last[1] is image):
                continue
            began = time.perf_counter()
            try:
                preview = draw_preview(image, config)
                preview = dataclasses.replace(preview, seconds=time.perf_counter() - began)
                self._publish(preview)
            except Exception:  # one bad frame must not end the preview
                log.exception("could not draw the tuning preview")
            last = (config, image)

    def stop(self) -> None:
        self._running = False
        self._event.set()
        self._thread.join(timeout=5)


class TuningPanel:
    """One page's tuning folder (built last on the page: `order` puts it below the others)."""

    def __init__(self, client: viser.ClientHandle, values: dict[str, Any], names: list[str]) -> None:
        self.client = client
        gui = client.gui
        self._sent: dict[tuple[int, str], Any] = {}
        with gui.add_folder("Tuning (perception)", order=10_000, expand_by_default=False):
            self.about = gui.add_markdown("")
            self.inputs: dict[str, Any] = {
                "segmentation": gui.add_dropdown(
                    "Segmentation", SEGMENTATIONS, initial_value=values["segmentation"]
                )
            }
            handle: Any
            for name, slider in SLIDERS.items():
                initial = values[name]
                if name in INTEGERS:
                    handle = gui.add_slider(
                        slider.label, int(slider.low), int(slider.high), int(slider.step), int(initial)
                    )
                else:
                    handle = gui.add_slider(
                        slider.label, slider.low, slider.high, slider.step, float(initial)
                    )
                self.inputs[name] = handle
            self.preview = gui.add_image(np.zeros((PREVIEW_WIDTH, PREVIEW_WIDTH, 3), np.uint8), format="jpeg")
            self.line = gui.add_markdown("")
            self.name = gui.add_text("Profile name", "", hint="letters, digits, '-' or '_'")
            self.save = gui.add_button("Save profile", color="blue")
            self.choice = gui.add_dropdown("Profile", names or ("(none)",))
            self.load = gui.add_button("Load", color="gray")

    def update(self, handle: Any, attribute: str, value: Any) -> None:
        key = (id(handle), attribute)
        if self._sent.get(key, object()) != value:
            self._sent[key] = value
            setattr(handle, attribute, value)

    def sync(self, values: dict[str, Any]) -> None:
        """Set the inputs to the tuned values (an observer's follow the controller's; the
        controller's after a Load or a refused edit). The controller's own inputs are otherwise
        left alone: viser runs callbacks on a thread pool, so a value sent back while a slider
        is being dragged could land after a newer one and pull the slider back."""
        for name, handle in self.inputs.items():
            if handle.value != values[name]:
                handle.value = values[name]

    def show(self, values: dict[str, Any], refusal: str | None, about: str, names: list[str]) -> None:
        """The tuned values on a page that may not tune, its inputs disabled, and the profiles to load."""
        if refusal is not None:
            self.sync(values)
        for handle in self.inputs.values():
            self.update(handle, "disabled", refusal is not None)
        for handle in (self.name, self.save, self.choice, self.load):
            self.update(handle, "disabled", refusal is not None)
        self.update(
            self.about, "content", about + ("" if refusal is None else f"  \n<small>{refusal}</small>")
        )
        options = tuple(names) or ("(none)",)
        if tuple(self.choice.options) != options:
            self.choice.options = options


class Tuning:
    """The tuning panels of every page around one `Tuner` and one `Preview`."""

    def __init__(
        self,
        engine: TrialEngine,
        live: LiveCamera,
        control: ControlLock,
        profiles: Path,
        stretch_cm: Callable[[], float],
        set_stretch_cm: Callable[[float], None],
        notify: Callable[[Any, str, str, Any], None],
        changed: Callable[[], None],
    ) -> None:
        self.tuner = Tuner(engine, control, profiles, stretch_cm, set_stretch_cm)
        self.notify, self.changed = notify, changed
        self.panels: dict[int, TuningPanel] = {}
        self._lock = threading.Lock()
        self._refreshing = threading.Lock()
        self._last: PreviewImage | None = None

        def frame() -> np.ndarray | None:
            try:
                latest = live.latest()
            except DeviceUnavailable:  # the console's frame loop reports it; the preview waits
                return None
            return None if latest is None else latest.image

        self.preview = Preview(frame, self._publish, self.tuner.config)
        self.tuner.on_change.append(self.preview.want)

    def connect(self, client: viser.ClientHandle) -> None:
        panel = TuningPanel(client, self.tuner.values(), self.tuner.names())
        for name, handle in panel.inputs.items():
            handle.on_update(self._guard(panel, self._editor(name)))
        # what a page sent is checked before viser casts it (`true` or 2.5 would become a grid of 1 or 2)
        check_before_cast(
            client,
            panel.inputs,
            checked,
            lambda name, error: self.notify(client, "Bad input", str(error), "red"),
        )
        panel.save.on_click(self._guard(panel, self._save))
        panel.load.on_click(self._guard(panel, lambda event: self._load(event, panel)))
        with self._lock:
            self.panels[client.client_id] = panel
            last = self._last
        if last is not None:
            panel.preview.image = last.image
        self.refresh()

    def drop(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self.panels.pop(client.client_id, None)

    def _guard(self, panel: TuningPanel, handler: Callable[[Any], None]) -> Callable[[Any], None]:
        """A tuning callback: a refused or bad edit is one line to the page that sent it, and its
        inputs go back to the tuned values."""

        def callback(event: Any) -> None:
            if event.client_id is None:
                return  # the server's own assignment (a revert, an observer following)
            try:
                handler(event)
            except BadMessage as error:
                log.warning("bad tuning message from client %s: %s", event.client_id, error)
                panel.sync(self.tuner.values())
                self.notify(event.client, "Bad input", str(error), "red")
            except USER_ERRORS as error:  # ActionError among them
                panel.sync(self.tuner.values())
                self.notify(event.client, "Not done", str(error), "red")
            except Exception as error:
                log.exception("tuning callback failed")
                self.notify(event.client, "Unexpected error", f"{type(error).__name__}: {error}", "red")
            self.refresh()

        return callback

    def _editor(self, name: str) -> Callable[[Any], None]:
        def edit(event: Any) -> None:
            self.tuner.set(event.client_id, name, event.target.value)

        return edit

    def _save(self, event: Any) -> None:
        with self._lock:
            panel = self.panels.get(event.client_id)
        name = "" if panel is None else str(panel.name.value)
        profile = self.tuner.save(event.client_id, name)
        self.notify(
            event.client, "Profile saved", f"{profile_path(profile.name, self.tuner.profiles)}", "green"
        )
        self.changed()  # the trial panel's stretch is the profile's

    def _load(self, event: Any, panel: TuningPanel) -> None:
        profile = self.tuner.load(event.client_id, str(panel.choice.value))
        panel.sync(self.tuner.values())
        self.notify(event.client, "Profile loaded", f"{profile.name}: the next trial runs it", "green")
        self.changed()

    def _publish(self, preview: PreviewImage) -> None:
        with self._lock:
            self._last = preview
            panels = list(self.panels.values())
        line = f"_{preview.line} · preview drawn in {preview.seconds * 1000:.0f} ms_"
        for panel in panels:
            panel.preview.image = preview.image
            panel.update(panel.line, "content", line)

    def refresh(self) -> None:
        """Every page's tuning inputs as they are now (the console calls this with its refresh)."""
        with self._refreshing:
            with self._lock:
                panels = list(self.panels.values())
            if not panels:
                return
            values, about, names = self.tuner.values(), self.tuner.describe(), self.tuner.names()
            for panel in panels:
                panel.show(values, self.tuner.refusal(panel.client.client_id), about, names)

    def stop(self) -> None:
        self.preview.stop()
