"""Replay: the viser viewer in real headless Chromium, and the self-contained HTML export."""

import cv2
import numpy as np
import pytest

from app.engine import StopRule, TrialConfig, TrialEngine
from app.policies import PolicyContext, make_policy
from app.replay import ReplayViewer, export_html, render_step
from app.session import load_session
from robot.sim.rig import open_sim_rig

from .browser import wait_for


@pytest.fixture(scope="module")
def sessions(tmp_path_factory):
    root = tmp_path_factory.mktemp("replay-sessions")
    folders = []
    with open_sim_rig() as rig:
        for policy in ("mword", "random"):
            engine = TrialEngine(rig, TrialConfig(stop=StopRule(max_steps=2)), root)
            engine.start_trial(policy, "easy", 0, root / policy)
            engine.run_policy(make_policy(policy, PolicyContext(engine.config.mword, 0, rig)))
            engine.close()
            folders.append(root / policy)
    return folders


def screenshot(page) -> np.ndarray:
    return cv2.imdecode(np.frombuffer(page.screenshot(), np.uint8), cv2.IMREAD_COLOR)


def cloth_fraction(image: np.ndarray) -> float:
    blue, green, red = image[..., 0].astype(int), image[..., 1].astype(int), image[..., 2].astype(int)
    return float(np.mean((blue > 120) & (blue > red + 60) & (blue > green + 30)))


def test_each_step_shows_its_frame_and_the_action_taken_from_it(sessions):
    session = load_session(sessions[0])
    assert len(session.steps) >= 2
    first = render_step(session, 0, __import__("perception").MwordConfig())
    assert "step 0" in first.text and "next: mword push" in first.text


def test_the_viewer_streams_step_frames_to_chromium_and_scrubs(browser, sessions):
    viewer = ReplayViewer(sessions, port=0)
    try:
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        images = []
        page.on(
            "websocket",
            lambda socket: socket.on(
                "framereceived", lambda payload: images.append(len(payload)) if len(payload) > 5_000 else None
            ),
        )
        page.goto(f"http://127.0.0.1:{viewer.server.get_port()}")
        page.locator("canvas").first.wait_for()
        wait_for(lambda: (page.wait_for_timeout(100), images)[1], what="the first frames")
        page.wait_for_timeout(1500)  # textures decoded and drawn
        shot = screenshot(page)
        canvas = page.locator("canvas").first.bounding_box()
        left = shot[:, int(canvas["x"]) : int(canvas["x"] + canvas["width"] / 2)]
        right = shot[:, int(canvas["x"] + canvas["width"] / 2) : int(canvas["x"] + canvas["width"])]
        for half in (left, right):  # one session's blue cloth on each side
            assert cloth_fraction(half) > 0.01
        assert page.get_by_text("step 0 of").count() == 2
        before = len(images)
        slider = page.get_by_role("slider").first
        slider.focus()
        page.keyboard.press("ArrowRight")
        wait_for(lambda: viewer.current == 1, what="the slider moving to step 1")
        wait_for(lambda: (page.wait_for_timeout(100), len(images) > before)[1], what="the step-1 frames")
        page.wait_for_timeout(1000)
        assert page.get_by_text("step 1 of").count() >= 1
        assert np.abs(screenshot(page).astype(int) - shot.astype(int)).mean() > 0.5  # the picture changed
        page.close()
    finally:
        viewer.stop()


def test_the_html_export_opens_without_a_server_and_shows_the_first_frame(browser, sessions, tmp_path):
    out = export_html(sessions, tmp_path / "replay.html")
    page = browser.new_page()
    page.goto(out.as_uri())
    page.wait_for_function("document.getElementById('frame-0').naturalWidth > 0")
    assert page.evaluate("document.getElementById('frame-0').naturalWidth") == 720
    first_src = page.get_attribute("#frame-0", "src")
    assert first_src.startswith("data:image/jpeg;base64,")
    assert "step 0 of" in page.inner_text("#caption-0")
    page.click("#next")
    assert page.get_attribute("#frame-0", "src") != first_src
    assert "step 1 of" in page.inner_text("#caption-0")
    page.close()
