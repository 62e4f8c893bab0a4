"""One client's panel: its own widgets (viser's `client.gui`), so what a page shows and which
inputs it enables are that page's alone. The console wires the callbacks and decides the state;
this module only builds the widgets and applies a `PanelView` to them, sending only changes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import viser
import viser.uplot

from perception.overlay import HEATMAP_FULL_SCALE, HEATMAP_LEVELS, LEGEND, colour_bar
from robot.tasks import TASKS

from . import plots
from .settings import TrialSettings

SETTINGS = (
    "actor",
    "task",
    "seed",
    "stretch_cm",
    "max_steps",
    "target_rc",
    "participant",
    "assisted",
    "cloth",
    "replicate",
)
# Read once at Start, so a trial keeps one stop rule and one stretch: locked while it runs.
TRIAL_FIXED = ("stretch_cm", "max_steps", "target_rc")
NEXT_START = "The stop rule: fixed while a trial runs (applies at the next Start)"
LAYERS = (
    ("heatmap", "Heatmap"),
    ("arrows", "Per-block arrows"),
    ("center_block", "Centre block"),
    ("com", "Centre of mass"),
    ("action", "Proposal / plan"),
)
ESTOP_KEY: Literal["S"] = "S"  # a letter no field is focused for; viser ignores hotkeys while typing
SHORTCUTS = (
    f"**Keys:** {ESTOP_KEY} = E-STOP · Enter = Execute · Esc = cancel clicks (not while typing in a field)"
)
HEADER = "E-stop & status"


@dataclass(frozen=True)
class PanelView:
    """What one page should show now."""

    banner: str
    status: str
    steps_table: str
    settings: dict[str, Any]
    auto_run: bool
    controlling: bool
    someone_controls: bool
    busy: bool
    estop: bool
    can_execute: bool
    can_finish: bool = False  # a trial is running and nothing moves: Done may end it
    blind: bool = False  # a blind human arm: the overlay boxes are off and locked
    trial_running: bool = False  # the trial's own settings (its stop rule, its stretch) are locked


def _html_swatch(label: str, bgr: tuple[int, int, int]) -> str:
    colour = f"rgb({bgr[2]},{bgr[1]},{bgr[0]})"
    return (
        f'<div style="display:flex;gap:6px;align-items:center;font-size:0.85em">'
        f'<span style="width:14px;height:14px;background:{colour};border:1px solid #333;'
        f'flex:none"></span>{label}</div>'
    )


def add_plot(gui: Any, content: plots.PlotContent, title: str, y_label: str, aspect: float) -> Any:
    """A live plot with its legend shown (the actors' names in their image colours)."""
    return gui.add_uplot(
        content.data,
        content.series,
        title=title,
        aspect=aspect,
        legend=viser.uplot.Legend(show=True, live=False),
        scales=content.scales,
        axes=(viser.uplot.Axis(label="step", incrs=(1, 2, 5, 10, 20, 50)), viser.uplot.Axis(label=y_label)),
    )


class ClientPanel:
    def __init__(
        self,
        client: viser.ClientHandle,
        settings: TrialSettings,
        actors: tuple[str, ...],
        sim: bool,
        study: bool = False,
    ) -> None:
        self.client = client
        gui = client.gui
        self._sent: dict[tuple[int, str], Any] = {}
        # The header is a panel of its own, docked above the scrolling control panel: E-STOP, whose
        # the console is and what it does stay on screen at any scroll and window size (issue 21).
        self.header = gui.add_panel()
        with self.header.add_tab(HEADER):
            self.banner = gui.add_html("")
            self.estop = gui.add_button(
                "E-STOP", color="red", hint=f"Stop robot motion now (anyone may press it; key {ESTOP_KEY})"
            )
            self.release_estop = gui.add_button("Release e-stop / recover", color="orange", visible=False)
            self.take = gui.add_button("Take control", color="violet")
            self.request = gui.add_button(
                "Request control", color="violet", hint="Ask the page with control to hand it over"
            )
            self.release = gui.add_button("Release control", color="gray")
            self.status = gui.add_markdown("")
        self.header.dock_above(gui.main_panel)  # the console docks the main panel right first
        self.estop_key = gui.add_command(
            "E-STOP", hotkey=ESTOP_KEY, description="Stop robot motion now (anyone may press it)"
        )
        self.study_folder = gui.add_folder("Study", visible=study)
        self.study_start: Any = None  # the study's Start button, when the console walks a plan
        self.progress = gui.add_progress_bar(100.0, animated=True, visible=False, color="blue")
        empty = plots.trial_curves(None, [], [])
        self.plot = add_plot(
            gui,
            plots.content(empty, settings.max_steps, settings.target_rc),
            "rC per step — solid: this trial · dashed: pair arms · dotted: stop target",
            "rC",
            2.0,
        )
        self.height_plot = add_plot(
            gui,
            plots.content(empty, settings.max_steps),
            "Wrinkle height per step (depth camera)",
            "mm RMS",
            3.0,
        )
        with gui.add_folder("Trial"):
            self.inputs: dict[str, Any] = {
                "actor": gui.add_dropdown("Actor", actors, initial_value=settings.actor),
                "participant": gui.add_text(
                    "Participant", settings.participant, hint="Who acts; recorded and named on every page"
                ),
                "task": gui.add_dropdown("Task", TASKS, initial_value=settings.task),
                "seed": gui.add_number("Seed", settings.seed, min=0, step=1, visible=sim),
                "stretch_cm": gui.add_number(
                    "Stretch (cm)",
                    settings.stretch_cm,
                    min=0.5,
                    max=50.0,
                    step=0.5,
                    hint="Fixed push distance on the cloth, shared by the human and every policy; "
                    "fixed while a trial runs (applies at the next Start)",
                ),
                "max_steps": gui.add_number(
                    "Max steps", settings.max_steps, min=1, max=10_000, step=1, hint=NEXT_START
                ),
                "target_rc": gui.add_number(
                    "Stop at rC >", settings.target_rc, min=0.5, max=1.0, step=0.005, hint=NEXT_START
                ),
                "assisted": gui.add_checkbox(
                    "Human sees mWORD (assisted)",
                    settings.assisted,
                    hint="Off: a human arm is blind (camera image and own clicks only), as in the thesis",
                ),
                "cloth": gui.add_text(
                    "Cloth", settings.cloth, visible=not sim, hint="Label of the cloth used"
                ),
                "replicate": gui.add_number(
                    "Replicate",
                    settings.replicate,
                    min=1,
                    step=1,
                    visible=not sim,
                    hint="Run number on this cloth",
                ),
            }
            self.capture = gui.add_button("Capture flat reference", visible=not sim)
            self.start = gui.add_button("Start trial (reset / crumple)", color="blue")
            self.execute = gui.add_button("Execute", color="green")
            self.done = gui.add_button("Done (end this trial)", color="teal")
            self.cancel = gui.add_button("Cancel clicks", color="gray")
            self.auto = gui.add_checkbox("Auto-run policy", False)
            gui.add_markdown(SHORTCUTS)
        self.steps = gui.add_markdown("")
        self.pair_folder = gui.add_folder("Side by side", expand_by_default=False)
        with gui.add_folder("Overlay (this page only)", expand_by_default=False):
            self.layers = {name: gui.add_checkbox(label, True) for name, label in LAYERS}
            self.reach = gui.add_checkbox(
                "Arm's reach (dashed outline)", True, hint="Where the finger may press: the robot's limits"
            )
            gui.add_html("".join(_html_swatch(label, colour) for label, colour in LEGEND))
            gui.add_image(colour_bar()[..., ::-1], label=None, format="png")
            levels = ", ".join(f"{level:g}" for level in HEATMAP_LEVELS)
            gui.add_markdown(
                f"_Heatmap: wrinkle magnitude (Gabor contrast, no unit) on a fixed scale, 0 (no tint) → "
                f"{HEATMAP_FULL_SCALE:g} (yellow), colour ∝ √magnitude; lines at {levels}. Its scale bar "
                f"is drawn on the image, bottom left._"
            )
        with gui.add_folder("View", expand_by_default=False):
            self.reset_view = gui.add_button("Reset view", color="gray")
        self.enter = gui.add_command("Execute", hotkey="enter", description="Execute the planned push")
        self.escape = gui.add_command("Cancel clicks", hotkey="escape", description="Forget the clicks")

    def update(self, handle: Any, attribute: str, value: Any) -> None:
        """Send a property only when it changed (every assignment is a websocket message)."""
        key = (id(handle), attribute)
        if self._sent.get(key, object()) != value:
            self._sent[key] = value
            setattr(handle, attribute, value)

    def show(self, view: PanelView) -> None:
        self.update(self.banner, "content", view.banner)
        self.update(self.status, "content", view.status)
        self.update(self.progress, "visible", view.busy)
        self.update(self.steps, "content", view.steps_table)
        observer = not view.controlling
        for name, handle in self.inputs.items():
            self.revert(name, view.settings[name])
            locked = view.trial_running and name in TRIAL_FIXED
            self.update(handle, "disabled", observer or view.busy or locked)
        self.update(self.auto, "disabled", observer or view.estop)
        self.revert_auto(view.auto_run)
        self.update(self.start, "disabled", observer or view.busy or view.estop)
        self.update(self.capture, "disabled", observer or view.busy or view.estop)
        self.update(self.execute, "disabled", observer or not view.can_execute)
        self.update(self.done, "disabled", observer or not view.can_finish)
        if self.study_start is not None:
            self.update(self.study_start, "disabled", observer or view.busy or view.estop)
        for box in self.layers.values():
            self.update(box, "disabled", view.blind)
        self.update(self.cancel, "disabled", observer or view.busy)
        self.update(self.take, "disabled", view.someone_controls)
        self.update(self.request, "visible", view.someone_controls and observer)
        self.update(self.release, "disabled", observer)
        self.update(self.release_estop, "visible", view.estop)
        self.update(self.release_estop, "disabled", observer)
        self.update(self.estop, "label", "E-STOP (engaged)" if view.estop else "E-STOP")

    def revert(self, name: str, value: Any) -> None:
        handle = self.inputs[name]
        if handle.value != value:
            handle.value = value

    def revert_auto(self, value: bool) -> None:
        if self.auto.value != value:
            self.auto.value = value  # type: ignore[misc]  # viser's stub marks it read-only; it is not

    def show_plot(self, plot: Any, content: plots.PlotContent) -> None:
        """Send a plot's data, series and scales, each only when it changed."""
        old = plot.data
        if len(old) != len(content.data) or not all(
            np.array_equal(a, b, equal_nan=True) for a, b in zip(old, content.data, strict=True)
        ):
            plot.data = content.data
        self.update(plot, "series", content.series)
        self.update(plot, "scales", content.scales)
