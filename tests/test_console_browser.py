"""End to end in real headless Chromium: frame on screen, human clicks, Execute, session log."""

import json

import numpy as np
import pytest

from app.console import Console
from app.engine import TrialEngine
from robot.live import LiveCamera
from robot.sim.rig import open_sim_rig

from .browser import pixel_to_page, wait_for

IMAGE_BYTES = 5_000  # a camera frame message; GUI messages are far smaller


@pytest.fixture(scope="module")
def console(tmp_path_factory):
    backend = open_sim_rig()
    backend.camera = LiveCamera(backend.camera)
    sessions = tmp_path_factory.mktemp("sessions")
    engine = TrialEngine(backend, sessions_root=sessions)
    backend.tasks.load("easy", 1)
    engine.observe()
    console = Console(backend, engine, "127.0.0.1", 0, "easy", 1, actor="human")
    yield console
    console.stop()
    engine.close()
    backend.close()


def open_page(browser, console):
    before = set(console.server.get_clients())
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    images = []
    page.on("websocket", lambda socket: socket.on(
        "framereceived", lambda payload: images.append(len(payload)) if len(payload) > IMAGE_BYTES else None))
    page.goto(f"http://127.0.0.1:{console.server.get_port()}")
    new = wait_for(lambda: sorted(set(console.server.get_clients()) - before), what="a new client")
    client = console.server.get_clients()[new[0]]
    page.locator("canvas").first.wait_for()
    deadline = page.evaluate("Date.now()") + 20_000
    while not images and page.evaluate("Date.now()") < deadline:
        page.wait_for_timeout(100)  # Playwright dispatches websocket events while waiting
    assert images, "no camera frame reached the browser"
    page.wait_for_timeout(1500)  # the image texture is decoded and on screen
    return page, client


def click_pixel(page, console, client, pixel):
    x, y = pixel_to_page(page, client, pixel, console.width, console.height, console.render_w, console.render_h)
    page.mouse.click(x, y)


def steps_of(console):
    path = console.engine.trial.folder / "steps.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def test_human_clicks_point_and_direction_then_execute_logs_the_step(browser, console):
    page, client = open_page(browser, console)
    page.get_by_role("button", name="Take control").click()
    wait_for(lambda: console.state.controller == client.client_id, what="control taken")
    page.get_by_role("button", name="Start trial (reset / crumple)").click()
    wait_for(lambda: console.engine.trial is not None and len(console.engine.trial.coverages) == 1, what="step 0")
    page.wait_for_timeout(1000)

    result = console.engine.last.result
    first = result.operation_point
    direction = np.array(result.stretch_direction)
    second = tuple(np.add(first, direction * 60))
    click_pixel(page, console, client, first)
    pending = wait_for(lambda: console.state.clicks.pending, what="the pending first click")
    assert np.allclose(pending, first, atol=2.0)
    page.wait_for_timeout(200)  # the browser forwards node clicks at most every 50 ms
    click_pixel(page, console, client, second)
    planned = wait_for(lambda: console.state.clicks.planned, what="the planned action")
    assert np.allclose(planned.start, first, atol=2.0)
    assert np.allclose(np.subtract(planned.end, planned.start), direction * console.engine.config.stretch_px, atol=4.0)

    page.get_by_role("button", name="Execute").click()
    wait_for(lambda: len(steps_of(console)) == 2, timeout=30, what="step 1 in the session log")
    step = steps_of(console)[1]
    assert step["policy"] == "human"
    assert np.allclose(step["action"]["pixels"]["start"], first, atol=2.0)
    assert step["coverage"] > 0 and step["relative_coverage"] > 0
    assert (console.engine.trial.folder / step["frame"]).is_file()
    assert step["coverage"] != steps_of(console)[0]["coverage"]
    page.close()


def test_an_observers_clicks_and_buttons_are_ignored(browser, console):
    controller, _ = open_page(browser, console)
    controller.get_by_role("button", name="Take control").click()
    wait_for(lambda: console.state.controller is not None, what="control taken")
    holder = console.state.controller
    if console.engine.trial is None:
        controller.get_by_role("button", name="Start trial (reset / crumple)").click()
        wait_for(lambda: console.engine.trial is not None, what="a trial")
    observer, observer_client = open_page(browser, console)
    steps_before = len(console.engine.trial.coverages)
    console.state.clicks.clear()
    click_pixel(observer, console, observer_client, console.engine.last.result.operation_point)
    observer.wait_for_timeout(800)
    assert console.state.clicks.pending is None
    observer.get_by_role("button", name="Execute").click()
    observer.get_by_role("button", name="Take control").click()
    observer.wait_for_timeout(1000)
    assert console.state.controller == holder
    assert len(console.engine.trial.coverages) == steps_before
    assert "observing" in console.state.message or "holds control" in console.state.message
    observer.close()
    controller.close()
