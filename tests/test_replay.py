"""Replay: the viser viewer in real headless Chromium, the self-contained HTML export, and
sessions with missing frames, frame paths outside the folder and hostile text."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.cli import main
from app.engine import StopRule, TrialConfig, TrialEngine
from app.policies import PolicyContext, make_policy
from app.replay import ReplayViewer, export_html, render_step
from app.replay.export import script_json
from app.replay.steps import crop_box, load_frame, series_label, session_config
from app.replay.viewer import PAUSE, PLAY
from app.session import SessionError, load_session
from perception.segmentation import segment_cloth
from robot.sim.rig import open_sim_rig
from tests.headless import wait_for

HOSTILE = "</script><script>alert(1)</script>"
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def sessions(tmp_path_factory):
    root = tmp_path_factory.mktemp("replay-sessions")
    folders = []
    with open_sim_rig() as rig:
        for policy, steps in (("mword", 2), ("random", 1)):
            engine = TrialEngine(rig, TrialConfig(stop=StopRule(max_steps=steps)), root)
            engine.start_trial(policy, "easy", 0, root / policy)
            engine.run_policy(make_policy(policy, PolicyContext(engine.config.mword, 0, rig)))
            engine.close()
            folders.append(root / policy)
    return folders


def screenshot(page) -> np.ndarray:
    return cv2.imdecode(np.frombuffer(page.screenshot(), np.uint8), cv2.IMREAD_COLOR)


def cloth_fraction(image: np.ndarray) -> float:
    """The share of saturated pixels: every seed's fabric is a saturated colour, the table and a
    placeholder are not."""
    return float(np.mean(cv2.cvtColor(image, cv2.COLOR_BGR2HSV)[..., 1] > 80))


def copy_session(folder, tmp_path, name="copy"):
    target = tmp_path / name
    shutil.copytree(folder, target)
    return target


def rewrite_steps(folder, change):
    path = folder / "steps.jsonl"
    steps = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    change(steps)
    path.write_text("".join(json.dumps(s) + "\n" for s in steps))


def test_each_step_shows_its_frame_the_action_taken_and_the_actor(sessions):
    session = load_session(sessions[0])
    first = render_step(session, 0, session_config(session))
    assert "step 0 of 2" in first.text and "next: mword push" in first.text
    last = render_step(session, 2, session_config(session))
    assert f"end: {session.outcome.stop}" in last.text  # the stop from the outcome
    red = (first.image[..., 2] > 200) & (first.image[..., 1] < 60) & (first.image[..., 0] < 60)
    assert red.sum() > 200  # mWORD's push drawn in red (and its name)


def test_the_recorded_mword_decision_is_drawn_not_recomputed_from_the_jpeg(sessions, tmp_path):
    """The box is where the session says mWORD's centre block was; analysing the stored JPEG
    would put it where this frame's blocks are most wrinkled instead."""
    folder = copy_session(sessions[0], tmp_path)
    rewrite_steps(folder, lambda steps: steps[0]["mword"].update(center_block=[1, 1]))
    session = load_session(folder)
    image = render_step(session, 0, session_config(session)).image
    block = 720 // 12
    edge = image[block, block + 4 : 2 * block - 4]  # the box's top edge, inside its corners
    assert (edge >= 250).all()  # white where the recorded block is, on a grey table
    assert "mWORD: centre block (1, 1)" in render_step(session, 0, session_config(session)).text


def test_the_frames_are_cropped_to_the_cloth_and_the_legend_names_sessions_whole(sessions):
    loaded = [load_session(folder) for folder in sessions]
    box = crop_box(loaded, [session_config(s) for s in loaded])
    assert box is not None and box[2] - box[0] == box[3] - box[1] < 720
    for session in loaded:
        for index in range(len(session.steps)):
            cloth = segment_cloth(load_frame(session, session.steps[index])[0])
            assert cloth[box[1] : box[3], box[0] : box[2]].sum() == cloth.sum()  # no cloth cut off
            cropped = render_step(session, index, session_config(session), box).image
            assert cropped.shape[:2] == (box[3] - box[1], box[2] - box[0])
            assert cloth.sum() / cropped[..., 0].size > 1.15 * cloth.mean()  # it fills more of the image
    assert series_label(loaded[0], loaded) == "mword · easy seed 0"
    twin = [loaded[0], loaded[0]]
    assert series_label(loaded[0], twin) == f"mword · easy seed 0 · {loaded[0].header.id}"


def test_a_missing_frame_is_a_placeholder_not_a_dead_session(sessions, tmp_path):
    folder = copy_session(sessions[0], tmp_path)
    (folder / "frames" / "0001.jpg").unlink()
    session = load_session(folder)
    step = render_step(session, 1, session_config(session))
    assert "frame unavailable" not in step.text and "0001.jpg" in step.text
    assert step.image.shape == (720, 720, 3) and step.image.std() < 40  # the grey placeholder
    assert cloth_fraction(render_step(session, 0, session_config(session)).image) > 0.05  # others still show


def test_a_frame_path_outside_the_session_is_not_opened(sessions, tmp_path):
    folder = copy_session(sessions[0], tmp_path)
    outside = tmp_path / "secret.jpg"
    shutil.copy(folder / "frames" / "0000.jpg", outside)
    rewrite_steps(folder, lambda steps: steps[0].update(frame="../secret.jpg"))
    step = render_step(load_session(folder), 0, session_config(load_session(folder)))
    assert "outside the session folder" in step.text and cloth_fraction(step.image) == 0.0


def test_script_json_cannot_close_the_script_element_and_stays_json():
    for text in (HOSTILE, "<!-- a comment", "a & b > c"):
        assert "<" not in script_json({"policy": text}) and json.loads(script_json([text])) == [text]


def test_the_export_shows_hostile_session_text_as_text(browser, sessions, tmp_path):
    folder = copy_session(sessions[1], tmp_path)
    header = json.loads((folder / "session.json").read_text())
    (folder / "session.json").write_text(json.dumps({**header, "policy": HOSTILE}))
    rewrite_steps(folder, lambda steps: steps[-1].update(policy=HOSTILE, fault="<!-- not a comment"))
    out = export_html([folder], tmp_path / "hostile.html")
    page = browser.new_page()
    dialogs = []
    page.on("dialog", lambda dialog: (dialogs.append(dialog.message), dialog.dismiss()))
    page.goto(out.as_uri())
    page.wait_for_function("document.getElementById('frame-0').naturalWidth > 0")
    assert dialogs == []
    assert HOSTILE in page.inner_text("h3")
    page.click("#next")
    assert "fault: <!-- not a comment" in page.inner_text("#caption-0")
    page.close()


def box(page, selector: str) -> dict:
    return page.locator(selector).bounding_box()


@pytest.mark.parametrize("viewport", [(1400, 900), (1100, 700)], ids=["1400x900", "1100x700"])
def test_the_html_export_plays_by_keys_with_the_plot_beside_the_frames(browser, sessions, tmp_path, viewport):
    out = export_html(sessions, tmp_path / "replay.html")
    page = browser.new_page(viewport={"width": viewport[0], "height": viewport[1]})
    page.goto(out.as_uri())
    page.wait_for_function("document.getElementById('frame-0').naturalWidth > 0")
    frame, other, plot = box(page, "#frame-0"), box(page, "#frame-1"), box(page, "#plot")
    assert plot["x"] >= other["x"] + other["width"]  # beside the frames, not under them
    assert plot["y"] + plot["height"] <= viewport[1]  # above the fold
    assert frame["y"] + frame["height"] <= viewport[1] and frame["width"] > 0.3 * viewport[0]
    assert page.inner_text("#legend").splitlines()[:2] == ["mword · easy seed 0", "random · easy seed 0"]
    first_src = page.get_attribute("#frame-0", "src")
    assert "step 0 of 2" in page.inner_text("#caption-0")
    cursor = page.get_attribute("#cursor", "x1")
    page.keyboard.press("ArrowRight")
    assert page.get_attribute("#frame-0", "src") != first_src
    assert page.get_attribute("#cursor", "x1") != cursor
    assert page.get_attribute("#cursor", "x1") == page.get_attribute("#cursor", "x2")  # vertical
    page.click("#next")
    assert "finished at step 1" in page.inner_text("#caption-1")  # the shorter arm is not padded
    page.keyboard.press("ArrowLeft")
    page.keyboard.press("Home")
    assert page.input_value("#step") == "0"
    page.select_option("#speed", "4")
    page.keyboard.press(" ")
    assert page.inner_text("#play") == "❚❚ pause"
    wait_for(
        lambda: (page.wait_for_timeout(100), page.input_value("#step") == "2")[1],
        timeout=5,
        what="play to reach the last step",
    )
    wait_for(lambda: page.inner_text("#play") == "▶ play", timeout=5, what="play to stop at the end")
    assert page.get_by_text("step", exact=True).count() == 1  # the plot's x-axis title
    page.close()


def test_the_viewer_streams_step_frames_to_chromium_and_steps_per_page(browser, sessions):
    viewer = ReplayViewer(sessions, port=0)
    try:
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        images = []
        page.on(
            "websocket",
            lambda socket: socket.on(
                "framereceived", lambda payload: images.append(len(payload)) if len(payload) > 5_000 else None
            ),
        )
        page.goto(f"http://127.0.0.1:{viewer.server.get_port()}")
        page.locator("canvas").first.wait_for()
        # viser batches messages, so both sessions' images may come in one websocket frame; the
        # screenshot below checks that both are drawn
        wait_for(lambda: (page.wait_for_timeout(100), len(images) >= 1)[1], what="the first frames")
        canvas = page.locator("canvas").first.bounding_box()
        assert canvas["width"] < 1100  # beside the docked panel

        def both_halves_show_cloth():  # one session's blue cloth on each side, once decoded and drawn
            shot = screenshot(page)
            left = shot[:, int(canvas["x"]) : int(canvas["x"] + canvas["width"] / 2)]
            right = shot[:, int(canvas["x"] + canvas["width"] / 2) : int(canvas["x"] + canvas["width"])]
            return [shot] if min(cloth_fraction(left), cloth_fraction(right)) > 0.03 else None

        shot = wait_for(both_halves_show_cloth, timeout=40, what="both sessions' frames on screen")[0]
        assert page.get_by_text("step 0 of").count() == 2
        other = browser.new_page(viewport={"width": 1100, "height": 700})
        other.goto(f"http://127.0.0.1:{viewer.server.get_port()}")
        wait_for(lambda: len(viewer.pages) == 2, what="a second page")
        before = len(images)
        page.keyboard.press("ArrowRight")  # the viewer's key (a viser command), not the slider's
        first_page = min(viewer.pages.values(), key=lambda p: p.client.client_id)
        wait_for(lambda: first_page.step == 1, what="the first page at step 1")
        wait_for(lambda: (page.wait_for_timeout(100), len(images) > before)[1], what="the step-1 frames")
        assert max(viewer.pages.values(), key=lambda p: p.client.client_id).step == 0  # per page
        page.get_by_text("step 1 of").first.wait_for(timeout=30_000)  # the status line of step 1 ...
        assert page.get_by_text("finished at step 1").count() == 0  # ... in the same update as this
        wait_for(  # the step-1 picture decoded and drawn
            lambda: np.abs(screenshot(page).astype(int) - shot.astype(int)).mean() > 0.5,
            timeout=30,
            what="the picture to change",
        )
        assert first_page.step == 1  # one key press, one step (a second would have landed by now)
        x, cursor = first_page.plot.data[0], first_page.plot.data[-1]
        drawn = np.flatnonzero(~np.isnan(cursor))
        assert list(x[drawn]) == [1.0, 1.0] and cursor[drawn[0]] < cursor[drawn[1]]  # a vertical line
        page.get_by_role("button", name="step ▶").click()
        wait_for(lambda: first_page.step == 2, what="the step button")
        page.keyboard.press("ArrowLeft")
        wait_for(lambda: first_page.step == 1, what="the left key")
        first_page.speed.value = "0.25×"  # a step every 3.2 s: time to see the pause button
        page.keyboard.press("Space")
        wait_for(lambda: first_page.playing, what="Space to play")
        page.get_by_role("button", name=PAUSE).wait_for()
        wait_for(lambda: first_page.step == 2 and not first_page.playing, timeout=10, what="play to the end")
        page.get_by_role("button", name=PLAY).wait_for()
        other.close()
        page.close()
    finally:
        viewer.stop()


def synthetic_session(folder, steps: int, side: int = 320, camera=None):
    """A session of `steps` pushes with small grey frames (no cloth: mWORD skips them quickly)."""
    (folder / "frames").mkdir(parents=True)
    intrinsics = {"width": side, "height": side, "fx": 300.0, "fy": 300.0, "cx": side / 2, "cy": side / 2}
    header = {
        "format_version": 1,
        "id": folder.name,
        "policy": "random",
        "task": "easy",
        "seed": 0,
        "reference_coverage": 0.4,
        "camera": {"intrinsics": intrinsics if camera is None else camera},
    }
    (folder / "session.json").write_text(json.dumps(header))
    frame = cv2.imencode(".jpg", np.full((side, side, 3), 90, np.uint8))[1].tobytes()
    lines = []
    for k in range(steps + 1):
        (folder / "frames" / f"{k:04d}.jpg").write_bytes(frame)
        lines.append(
            json.dumps(
                {"step": k, "coverage": 0.3, "relative_coverage": 0.75, "frame": f"frames/{k:04d}.jpg"}
            )
        )
    (folder / "steps.jsonl").write_text("\n".join(lines) + "\n")
    return folder


def peak_rss_mb(code: str) -> float:
    """Peak resident memory of `python -c code`, run under a parent of its own so no earlier child
    of the test process counts."""
    wrapper = (
        "import resource, subprocess, sys;"
        "done = subprocess.run([sys.executable, '-c', sys.argv[1]], stdout=subprocess.DEVNULL);"
        "print(done.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)"
    )
    out = subprocess.run(
        [sys.executable, "-c", wrapper, code], capture_output=True, text=True, cwd=ROOT, check=True
    )
    returncode, kilobytes = out.stdout.split()
    assert returncode == "0", out.stderr[-2000:]
    return int(kilobytes) / 1024


@pytest.fixture(scope="module")
def long_session(tmp_path_factory):
    return synthetic_session(tmp_path_factory.mktemp("long") / "long", 3000)


def test_a_3000_step_session_exports_in_bounded_memory(long_session, tmp_path):
    out = tmp_path / "long.html"
    argv = ["replay", str(long_session), "--export", str(out)]
    code = f"from app.cli import main; raise SystemExit(main({argv!r}))"
    assert peak_rss_mb(code) < 500
    page = out.read_text()
    data = json.loads(page.split('<script type="application/json" id="data">')[1].split("</script>")[0])
    assert len(data[0]["frames"]) == len(data[0]["captions"]) == 3001
    assert data[0]["frames"][0].startswith("data:image/jpeg;base64,")


def test_scrubbing_a_3000_step_session_in_the_viewer_keeps_memory_bounded(long_session):
    code = (
        "from app.replay import ReplayViewer\n"
        f"viewer = ReplayViewer([__import__('pathlib').Path({str(long_session)!r})], port=0)\n"
        "for i in range(3001): viewer.rendered(0, i)\n"
        "viewer.stop()"
    )
    assert peak_rss_mb(code) < 500


@pytest.mark.parametrize(
    "camera, message",
    [
        (
            {"width": 40000, "height": 40000, "fx": 500.0, "fy": 500.0, "cx": 360.0, "cy": 360.0},
            "image size 40000×40000",
        ),
        ({"width": 720, "height": 720, "fx": 500.0, "fy": 500.0, "cx": 1e9, "cy": 360.0}, "principal point"),
        ({"width": 720, "height": 720, "fx": 1e6, "fy": 1e6, "cx": 360.0, "cy": 360.0}, "focal length"),
    ],
    ids=["huge-image", "cx-1e9", "focal-1e6"],
)
def test_implausible_session_intrinsics_are_one_line_for_export_and_viewer(tmp_path, capsys, camera, message):
    folder = synthetic_session(tmp_path / "odd", 1, camera=camera)
    assert main(["replay", str(folder), "--export", str(tmp_path / "odd.html")]) == 2
    err = capsys.readouterr().err
    assert message in err and "camera.intrinsics" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "odd.html").exists()
    with pytest.raises(SessionError, match=message):
        ReplayViewer([folder], port=0)


def test_a_placeholder_is_capped_in_size_whatever_the_camera(tmp_path):
    camera = {"width": 16000, "height": 12000, "fx": 9000.0, "fy": 9000.0, "cx": 8000.0, "cy": 6000.0}
    folder = synthetic_session(tmp_path / "big", 1, camera=camera)
    (folder / "frames" / "0001.jpg").unlink()
    session = load_session(folder)
    assert render_step(session, 1, session_config(session)).image.shape == (960, 1280, 3)


def test_the_viewer_shows_session_text_as_text_and_fetches_no_image_it_names(browser, tmp_path):
    import http.server
    import threading

    fetched = []

    class Recorder(http.server.BaseHTTPRequestHandler):
        def do_GET(self):  # noqa: N802 — the http.server name
            fetched.append(self.path)
            self.send_response(404)
            self.end_headers()

        def log_message(self, *args):
            pass

    site = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Recorder)
    threading.Thread(target=site.serve_forever, daemon=True).start()
    markdown = f"![x](http://127.0.0.1:{site.server_port}/tracker.png) **bold**"
    folder = synthetic_session(tmp_path / "marked", 1)
    rewrite_steps(folder, lambda steps: steps[0].update(fault=markdown))
    viewer = ReplayViewer([folder], port=0)
    try:
        page = browser.new_page()
        page.goto(f"http://127.0.0.1:{viewer.server.get_port()}")
        page.get_by_text("step 0 of 1").first.wait_for(timeout=30_000)
        assert page.get_by_text(f"fault: {markdown}").count() == 1  # as typed, not rendered
        assert page.locator(f"img[src*='{site.server_port}']").count() == 0  # no image element for it
        assert fetched == []
        page.close()
    finally:
        viewer.stop()
        site.shutdown()
