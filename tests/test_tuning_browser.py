"""The tuning panel in real headless Chromium: the controller changes the grid and the Gabor
orientations with the sliders, switches to HSV and watches the mask, saves a profile into a
temporary folder, and `mword trial --mword-config` that file records what was tuned, as does the
console's own next trial (during which the panel is disabled); an observer sees it disabled."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from playwright.sync_api import expect

from app.session import load_session
from tests.headless import save_shot, wait_for

from .browser import sim_console
from .test_console_browser import close_toasts, open_page, start_trial, take_control

ROOT = Path(__file__).resolve().parents[1]
SHOTS = os.environ.get("MWORD_SHOTS")  # a folder for the panel's screenshot, when one is wanted
FOLDER = "Tuning (perception)"


@pytest.fixture(scope="module")
def profiles(tmp_path_factory):
    return tmp_path_factory.mktemp("profiles")


@pytest.fixture(scope="module")
def console(tmp_path_factory, profiles):
    with sim_console(tmp_path_factory.mktemp("sessions"), "human", 1, profiles=profiles) as console:
        yield console


@pytest.fixture(autouse=True)
def released(console):
    """Every test starts with nobody in control (a closed page's loss of control may still be on its way)."""
    yield
    console.control.lose(None, "test over")


def row(page, label: str):
    """The panel row labelled `label` (viser draws the label beside its input)."""
    return page.locator(f"xpath=//label[text()='{label}']/ancestor::div[.//input or .//*[@role='slider']][1]")


def slider(page, label: str):
    """The slider's thumb (by CSS: viser hides a disabled slider's thumb from the accessibility tree)."""
    return row(page, label).locator("[role=slider]")


def nudge(page, label: str, key: str, times: int) -> None:
    """Move a slider by `times` steps with the keyboard, as a person fine-tuning it would."""
    thumb = slider(page, label)
    thumb.focus()
    for _ in range(times):
        thumb.press(key)


def test_a_profile_saved_in_the_panel_is_what_mword_trial_then_runs(browser, console, profiles, tmp_path):
    page, client = open_page(browser, console, 1400, 900)
    take_control(page, console, client)
    tuner = console.tuning.tuner
    page.get_by_text(FOLDER).click()
    nudge(page, "Orientations", "ArrowRight", 4)  # 8 → 12
    nudge(page, "Grid rows", "ArrowLeft", 2)  # 12 → 10
    wait_for(
        lambda: tuner.config.gabor.orientations == 12 and tuner.config.grid == (10, 12),
        what="the tuned orientations and grid",
    )
    assert console.engine.default_config.mword.grid == (10, 12)  # the console's next trial runs them
    page.get_by_label("Segmentation").click()
    page.get_by_role("option", name="hsv", exact=True).click()
    nudge(page, "S lo", "ArrowRight", 20)  # 60 → 80: the mask follows
    wait_for(lambda: tuner.config.hsv is not None and tuner.config.hsv.lo[1] == 80, what="S lo at 80")
    panels = console.tuning
    wait_for(lambda: panels._last is not None and panels._last.config == tuner.config, what="the preview")
    expect(page.get_by_text("coverage 0.").first).to_be_visible(timeout=20_000)

    name = row(page, "Profile name").locator("input")
    name.fill("../outside")
    name.press("Enter")
    page.get_by_role("button", name="Save profile").click()
    expect(page.get_by_text("is not allowed").first).to_be_visible(timeout=20_000)
    assert list(profiles.iterdir()) == [] and not (profiles.parent / "outside.json").exists()
    name.fill("browser-test")
    name.press("Enter")
    wait_for(
        lambda: console.tuning.panels[client.client_id].name.value == "browser-test", what="the name sent"
    )
    page.get_by_role("button", name="Save profile").click()
    saved = profiles / "browser-test.json"
    wait_for(saved.exists, what="the saved profile")
    assert json.loads(saved.read_text())["gabor"]["orientations"] == 12
    expect(page.get_by_text("browser-test").first).to_be_visible(timeout=20_000)  # the panel names it
    if SHOTS:
        close_toasts(page)
        page.get_by_text("Trial", exact=True).first.click()  # fold the trial inputs: the panel in view
        slider(page, "Orientations").scroll_into_view_if_needed()
        page.wait_for_timeout(1500)  # the preview image decoded and drawn
        save_shot(page, "tuning-panel-1400x900")
        page.get_by_text("Trial", exact=True).first.click()

    out = tmp_path / "trial"
    run = subprocess.run(
        [sys.executable, "-m", "app.cli", "trial", "--backend", "sim", "--policy", "mword"]
        + [
            "--task",
            "easy",
            "--seed",
            "0",
            "--max-steps",
            "1",
            "--mword-config",
            str(saved),
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr
    recorded = load_session(out).header.config
    assert recorded.profile == "browser-test"
    assert recorded.mword["grid"] == [10, 12] and recorded.mword["gabor"]["orientations"] == 12
    assert recorded.mword["hsv"] == {"lo": [0, 80, 40], "hi": [179, 255, 255]}
    assert recorded.mword["stretch"]["fixed_m"] == 0.09  # the console's Stretch (cm), 9

    start_trial(page, console)  # the console's own next trial runs the tuned profile too
    header = load_session(console.engine.trial.folder).header.config
    assert header.profile == "browser-test" and header.mword["grid"] == [10, 12]
    expect(slider(page, "Orientations")).to_have_attribute("aria-disabled", "true")  # not during a trial
    page.get_by_role("button", name="Done (end this trial)").click()
    wait_for(
        lambda: console.engine.trial.stop is not None and not console.engine.busy, what="the trial ended"
    )
    expect(slider(page, "Orientations")).not_to_have_attribute("aria-disabled", "true")
    page.close()


def test_an_observer_sees_the_tuning_panel_read_only(browser, console):
    controller, controller_client = open_page(browser, console)
    take_control(controller, console, controller_client)
    observer, _ = open_page(browser, console)
    observer.get_by_text(FOLDER).click()
    for label in ("Orientations", "Grid rows", "Gabor λ (px)", "S lo"):
        expect(slider(observer, label)).to_have_attribute("aria-disabled", "true", timeout=20_000)
    for label in ("Profile name", "Segmentation"):
        expect(row(observer, label).locator("input").first).to_be_disabled()
    expect(observer.get_by_role("button", name="Save profile")).to_be_disabled()
    observer.close()
    controller.close()
