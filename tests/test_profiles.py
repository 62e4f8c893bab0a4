"""Perception profiles (static/profiles/, `--mword-config`) and the stretch stated in metres."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from app.evaluation.trials import TrialSpec, run_trial
from app.profiles import PROFILES, load_profile
from app.session import load_session
from perception import MwordConfig
from perception.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]


def write(path: Path, data) -> Path:
    path.write_text(json.dumps(data))
    return path


def test_the_ready_profiles_load_and_the_sim_default_is_the_default():
    assert load_profile(PROFILES / "sim-default.json").mword == MwordConfig()
    d435 = load_profile(PROFILES / "d435-1280x720.json")
    assert d435.name == "d435-1280x720" and d435.mword.grid == (12, 21)
    assert (
        d435.mword.stretch.fixed_m == 0.09 and d435.mword.auto_segmentation == MwordConfig().auto_segmentation
    )


def test_a_partial_profile_fills_the_rest_from_the_defaults(tmp_path):
    profile = load_profile(write(tmp_path / "coarse.json", {"grid": [8, 8], "gabor": {"orientations": 12}}))
    assert profile.name == "coarse" and profile.mword.grid == (8, 8)
    assert (
        profile.mword.gabor.orientations == 12
        and profile.mword.gabor.wavelength == MwordConfig().gabor.wavelength
    )


@pytest.mark.parametrize(
    ("data", "named"),
    [
        ({"grdi": [8, 8]}, "unknown key grdi at $"),
        ({"gabor": {"orientation": 8}}, "unknown key orientation at $.gabor"),
        ({"grid": [8, "8"]}, "$.grid[1]"),
        ({"stretch": {"fixed_m": 5.0}}, "fixed_m must be 0.005 to 0.5 m"),
        ([1, 2], "a profile is a JSON object"),
    ],
)
def test_a_bad_profile_is_one_line_naming_the_file_and_key(tmp_path, data, named):
    path = write(tmp_path / "bad.json", data)
    with pytest.raises(ConfigError) as caught:
        load_profile(path)
    assert str(path) in str(caught.value) and named in str(caught.value) and "\n" not in str(caught.value)


def test_a_missing_or_folder_profile_is_one_line(tmp_path):
    with pytest.raises(ConfigError, match="no such profile file"):
        load_profile(tmp_path / "nope.json")
    with pytest.raises(ConfigError, match="is a folder"):
        load_profile(tmp_path)


def test_every_command_takes_a_profile_and_a_bad_one_is_one_line(tmp_path):
    bad = write(tmp_path / "bad.json", {"grid": "big"})
    for command in (
        ["trial"],
        ["bench", "--out", str(tmp_path / "out"), "--seeds", "0"],
        ["serve"],
        ["analyze", "x.png"],
    ):
        run = subprocess.run(
            [sys.executable, "-m", "app.cli", *command, "--mword-config", str(bad)],
            capture_output=True,
            text=True,
            cwd=ROOT,
            timeout=120,
        )
        assert run.returncode == 2 and "$.grid" in run.stderr, (command, run.stderr)
        assert len(run.stderr.strip().splitlines()) == 1 and "Traceback" not in run.stderr
    assert not (tmp_path / "out").exists()


def test_analyze_applies_the_profile_then_the_flags_on_top(tmp_path):
    profile = write(tmp_path / "p.json", {"grid": [6, 6], "gabor": {"orientations": 4}})
    image = str(ROOT / "static" / "sample_cloth.png")
    args = [sys.executable, "-m", "app.cli", "analyze", image, "--mword-config", str(profile)]
    for extra, grid in (([], [6, 6]), (["--grid", "9"], [9, 9])):
        run = subprocess.run([*args, *extra], capture_output=True, text=True, cwd=ROOT, timeout=120)
        assert run.returncode == 0, run.stderr
        assert json.loads(run.stdout)["grid"] == grid


def test_a_trial_with_a_profile_records_it_and_pushes_the_profiles_distance_in_metres(tmp_path):
    profile = load_profile(
        write(
            tmp_path / "short.json",
            {"grid": [10, 10], "gabor": {"orientations": 6}, "stretch": {"fixed_m": 0.07}},
        )
    )
    spec = TrialSpec("mword", "easy", 0, 1, tmp_path / "session", mword=profile.mword, profile=profile.name)
    run_trial(spec)
    session = load_session(tmp_path / "session")
    recorded = session.header.config
    assert recorded.profile == "short" and recorded.mword["grid"] == [10, 10]
    assert recorded.mword["gabor"]["orientations"] == 6 and recorded.mword["stretch"]["fixed_m"] == 0.07
    # the top camera sees 0.70 m of table across its 720 px, looking straight down
    assert recorded.mword["stretch"]["fixed_px"] == pytest.approx(0.07 * 720 / 0.70, rel=0.1)
    push = session.steps[1].action.metres
    assert push.requested_distance == pytest.approx(0.07, abs=1e-3)
