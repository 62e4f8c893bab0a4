"""The tuning panel's logic without a browser: who may tune, profile names, the save/load round trip
into the engine's next trial, and the preview's coalescing of slider bursts."""

import subprocess
import sys
import threading
from pathlib import Path

import cv2
import pytest

from app.actions import ActionError
from app.console.control import BadMessage, ControlLock
from app.console.tuning import Preview, PreviewImage, Tuner, draw_preview, with_value
from app.engine import TrialConfig, TrialEngine
from app.profiles import load_profile, profile_path
from perception import MwordConfig
from perception.errors import ConfigError, PerceptionError
from perception.segmentation import HsvBounds
from robot.sim.rig import open_sim_rig
from tests.headless import wait_for

from .browser import RawClient, sim_console

ROOT = Path(__file__).resolve().parents[1]
CONTROLLER, OBSERVER = 1, 2


@pytest.fixture(scope="module")
def rig():
    with open_sim_rig() as rig:
        yield rig


@pytest.fixture
def engine(rig, tmp_path):
    engine = TrialEngine(rig, TrialConfig(profile="sim-default"), sessions_root=tmp_path / "sessions")
    yield engine
    engine.close()


class Stretch:
    """The console's Stretch (cm) setting, as the tuner reads and sets it."""

    def __init__(self, cm: float) -> None:
        self.cm = cm

    def get(self) -> float:
        return self.cm

    def set(self, cm: float) -> None:
        self.cm = cm


def tuner_for(engine, folder: Path, stretch: Stretch) -> Tuner:
    control = ControlLock()
    control.take(CONTROLLER)
    return Tuner(engine, control, folder, stretch.get, stretch.set)


def test_a_tuned_value_is_the_next_trials_config_and_unsaved_edits_are_no_profile(engine, tmp_path):
    tuner = tuner_for(engine, tmp_path / "profiles", Stretch(9.0))
    assert engine.default_config.profile == "sim-default"
    tuner.set(CONTROLLER, "orientations", 12)
    tuner.set(CONTROLLER, "rows", 9)
    assert engine.default_config.mword.gabor.orientations == 12 and engine.default_config.mword.grid == (
        9,
        12,
    )
    assert engine.default_config.profile is None  # no longer the profile it came from


def test_an_observer_cannot_tune_and_nothing_changes(engine, tmp_path):
    tuner = tuner_for(engine, tmp_path / "profiles", Stretch(9.0))
    before = engine.default_config
    for change in (
        lambda: tuner.set(OBSERVER, "orientations", 12),
        lambda: tuner.save(OBSERVER, "mine"),
        lambda: tuner.load(OBSERVER, "sim-default"),
    ):
        with pytest.raises(ActionError, match="observing"):
            change()
    assert engine.default_config == before and tuner.config == before.mword
    assert not (tmp_path / "profiles").exists()


def test_nothing_is_tuned_while_a_trial_runs(engine, tmp_path):
    tuner = tuner_for(engine, tmp_path / "profiles", Stretch(9.0))
    engine.start_trial("mword", "easy", 0)
    with pytest.raises(ActionError, match="trial is running"):
        tuner.set(CONTROLLER, "orientations", 12)
    assert engine.trial is not None and engine.trial.config.mword.gabor.orientations == 8


@pytest.mark.parametrize("name", ["../escape", "a/b", ".hidden", "", "x" * 65, "with space", "ok.json"])
def test_a_bad_profile_name_is_one_line_and_writes_nothing(engine, tmp_path, name):
    folder = tmp_path / "profiles"
    tuner = tuner_for(engine, folder, Stretch(9.0))
    with pytest.raises(ConfigError) as caught:
        tuner.save(CONTROLLER, name)
    assert "\n" not in str(caught.value) and "letters, digits" in str(caught.value)
    assert not folder.exists() and not (tmp_path / "escape.json").exists()


def test_save_then_load_round_trips_through_the_strict_profile_loader(engine, tmp_path):
    folder, stretch = tmp_path / "profiles", Stretch(7.5)
    tuner = tuner_for(engine, folder, stretch)
    tuner.set(CONTROLLER, "segmentation", "hsv")
    tuner.set(CONTROLLER, "s_lo", 70)
    tuner.set(CONTROLLER, "cols", 10)
    tuner.set(CONTROLLER, "wavelength", 24.0)
    saved = tuner.save(CONTROLLER, "lab-cloth")
    on_disk = load_profile(profile_path("lab-cloth", folder))
    assert on_disk == saved and on_disk.name == "lab-cloth"
    assert on_disk.mword.hsv == HsvBounds((0, 70, 40), (179, 255, 255))
    assert on_disk.mword.grid == (12, 10) and on_disk.mword.gabor.wavelength == 24.0
    assert on_disk.mword.stretch.fixed_m == 0.075  # the console's stretch goes into the profile
    assert engine.default_config.profile == "lab-cloth"

    engine.default_config = TrialConfig()
    other_stretch = Stretch(9.0)
    fresh = tuner_for(engine, folder, other_stretch)
    assert fresh.names() == ["lab-cloth"]
    fresh.load(CONTROLLER, "lab-cloth")
    assert engine.default_config.mword == on_disk.mword and engine.default_config.profile == "lab-cloth"
    assert other_stretch.cm == 7.5 and fresh.values()["segmentation"] == "hsv"


def test_loading_a_missing_profile_is_one_line(engine, tmp_path):
    tuner = tuner_for(engine, tmp_path, Stretch(9.0))
    with pytest.raises(ConfigError, match="no such profile file"):
        tuner.load(CONTROLLER, "absent")


@pytest.mark.parametrize(
    "name, value, error",
    [
        ("rows", True, BadMessage),
        ("rows", 2.5, BadMessage),
        ("cols", 65, BadMessage),
        ("wavelength", float("nan"), BadMessage),
        ("segmentation", "otsu", BadMessage),
        ("ksize", 31, BadMessage),  # not a tuning input
        ("s_hi", 10, PerceptionError),  # S hi below S lo: HsvBounds's own line
    ],
)
def test_a_value_no_page_of_ours_sends_is_refused(name, value, error):
    config = MwordConfig(hsv=HsvBounds((0, 60, 40), (179, 255, 255)))
    with pytest.raises(error):
        with_value(config, config.hsv, name, value)


def test_the_preview_draws_the_newest_config_once_however_many_edits_arrive_while_it_works():
    image = cv2.imread(str(ROOT / "static" / "sample_cloth.png"))
    first, configs = MwordConfig(), [MwordConfig(grid=(rows, 12)) for rows in range(3, 40)]
    drawn: list[MwordConfig] = []
    working, release, finished = threading.Event(), threading.Event(), threading.Event()

    def publish(preview: PreviewImage) -> None:
        drawn.append(preview.config)
        working.set()
        release.wait(timeout=60)  # held here: every edit below arrives while this preview is drawn
        if preview.config == configs[-1]:
            finished.set()

    preview = Preview(lambda: image, publish, first)
    try:
        assert working.wait(timeout=60)
        for config in configs:
            preview.want(config)
        release.set()
        assert finished.wait(timeout=60)
        assert drawn == [first, configs[-1]]
    finally:
        preview.stop()


def test_the_preview_draws_the_mask_the_config_finds_or_says_why_not():
    image = cv2.imread(str(ROOT / "static" / "sample_cloth.png"))
    found = draw_preview(image, MwordConfig())
    assert found.line.startswith("coverage") and found.image.shape[1] == 480
    nothing = draw_preview(image, MwordConfig(hsv=HsvBounds((0, 0, 0), (179, 5, 5))))
    assert "no cloth" in nothing.line  # the analysis's own line


def test_the_preview_bench_prints_its_rate_on_both_frame_sizes():
    run = subprocess.run(
        [sys.executable, "bench/tuning.py", "--seconds", "0.3", "--pages", "1"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    lines = run.stdout.splitlines()
    assert [line.split()[0] for line in lines[1:]] == ["720x720", "1280x720"]
    assert all("previews/s" in line and "last value shown" in line for line in lines[1:])


def test_a_raw_page_cannot_tune_with_values_no_slider_sends_nor_as_an_observer(tmp_path):
    """What a hostile or broken client sends: `true` and 2.5 for the grid (viser would cast them to
    1 and 2), and an observer's edit; the tuned config stays and each sender is told."""
    with sim_console(tmp_path / "sessions", "mword", 1, profiles=tmp_path / "profiles") as console:
        tuning = console.tuning

        def connect():
            before = set(tuning.panels)
            client = RawClient(console.server.get_port())
            new = wait_for(  # viser builds a page's folders on its thread pool, each in its own time
                lambda: sorted((set(tuning.panels) & set(console.pages.pages)) - before),
                what="the raw client's panels",
            )
            return client, new[0]

        controller, cid = connect()
        controller.press(console.pages.pages[cid].panel.take)
        wait_for(lambda: console.control.holds(cid), what="control taken")
        rows = tuning.panels[cid].inputs["rows"]
        for value, refusal in [
            (True, "Grid rows must be a number, not True"),
            (2.5, "whole number, not 2.5"),
        ]:
            console.messages[cid] = ""
            controller.set_value(rows, value)
            wait_for(lambda refusal=refusal: refusal in console.messages.get(cid, ""), what=refusal)
        assert tuning.tuner.config.grid == (12, 12) and rows.value == 12
        controller.set_value(rows, 9)  # a whole number in range goes through
        wait_for(lambda: tuning.tuner.config.grid == (9, 12), what="the grid edit")

        observer, oid = connect()
        orientations = tuning.panels[oid].inputs["orientations"]
        observer.set_value(orientations, 12)
        wait_for(lambda: "observing" in console.messages.get(oid, ""), what="the observer told")
        assert tuning.tuner.config.gabor.orientations == 8 and orientations.value == 8  # reverted
        assert console.engine.default_config.mword.grid == (9, 12)
        observer.close()
        controller.close()
