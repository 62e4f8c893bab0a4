"""The console end to end in real headless Chromium (one shared browser and console; short
trials): clicks, Execute, the session log, the control lock as pages see it, per-page messages,
the e-stop, Auto-run to the stop rule and losing control mid-run."""

import json

import cv2
import numpy as np
import pytest
from playwright.sync_api import TimeoutError as PlaywrightTimeout
from playwright.sync_api import expect

from app.console.view import is_flat
from perception.segmentation import segment_cloth
from tests.headless import pixel_to_page, save_shot, wait_for

from .browser import sim_console

IMAGE_BYTES = 5_000  # a camera frame message; GUI messages are far smaller
START = "Start trial (reset / crumple)"
LAYER_LABELS = (
    "Heatmap",
    "Per-block arrows",
    "Centre block",
    "Centre of mass",
    "Proposal / plan",
    "Arm's reach (dashed outline)",
)


@pytest.fixture(scope="module")
def console(tmp_path_factory):
    with sim_console(tmp_path_factory.mktemp("sessions"), actor="human", max_steps=2) as console:
        yield console


@pytest.fixture(autouse=True)
def released(console):
    """Every test starts with nobody in control, the e-stop released and the actor human."""
    yield
    console.control.lose(None, "test over")
    if console.rig.robot.estopped():
        console.rig.robot.reset_stop()
    wait_for(lambda: not console.engine.busy, timeout=30, what="the console idle")
    console.state.settings.actor = "human"
    console.state.settings.max_steps = 2
    console.state.settings.stretch_cm = 9.0


def open_page(browser, console, width=1280, height=800):
    before = set(console.pages.pages)
    page = browser.new_page(viewport={"width": width, "height": height})
    images = []
    page.on(
        "websocket",
        lambda socket: socket.on(
            "framereceived",
            lambda payload: images.append(len(payload)) if len(payload) > IMAGE_BYTES else None,
        ),
    )
    page.goto(f"http://127.0.0.1:{console.server.get_port()}")
    new = wait_for(lambda: sorted(set(console.pages.pages) - before), what="a new page")
    client = console.pages.pages[new[0]].client
    page.locator("canvas").first.wait_for()
    deadline = page.evaluate("Date.now()") + 20_000
    while not images and page.evaluate("Date.now()") < deadline:
        page.wait_for_timeout(100)  # Playwright dispatches websocket events while waiting
    assert images, "no camera frame reached the browser"
    page.wait_for_timeout(1200)  # the texture decoded and on screen, the view fitted
    return page, client


def take_control(page, console, client):
    page.get_by_role("button", name="Take control").click()
    wait_for(lambda: console.control.holds(client.client_id), what="control taken")


def start_trial(page, console):
    trial = console.engine.trial
    page.get_by_role("button", name=START).click()
    if trial is not None and trial.stop is None:  # ending a running trial is confirmed first
        page.get_by_role("button", name="End it and start a new trial").click()
    wait_for(
        lambda: (
            console.engine.trial is not trial and console.engine.trial is not None and not console.engine.busy
        ),
        timeout=300,  # a first build of the task on a loaded machine (hard: 25-60 s and more)
        what="a new trial at step 0",
    )
    page.wait_for_timeout(500)


def click_pixel(page, console, client, pixel):
    """A person's click on image pixel (u, v); toasts over the image are closed first (a point under
    one would land on the toast, as it would for a person)."""
    close_toasts(page)
    x, y = pixel_to_page(page, client, pixel, console.layout)
    page.mouse.click(x, y)


def click_until(page, console, client, pixel, registered, what: str):
    """Click `pixel` until the console registers it: a toast that pops up over the image after the
    toasts were closed takes the click, as it would a person's, who then clicks again."""
    for _ in range(3):
        click_pixel(page, console, client, pixel)
        try:
            return wait_for(registered, timeout=10, what=what)
        except AssertionError:
            continue
    return wait_for(registered, timeout=1, what=what)


def steps_of(console):
    path = console.engine.trial.folder / "steps.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def test_human_clicks_point_and_direction_then_execute_logs_the_step(browser, console):
    page, client = open_page(browser, console)
    take_control(page, console, client)
    start_trial(page, console)
    result = console.engine.last.result
    first = result.operation_point
    direction = np.array(result.stretch_direction)
    pending = click_until(
        page, console, client, first, lambda: console.state.pending, "the pending first click"
    )
    assert np.allclose(pending, first, atol=2.0)
    page.wait_for_timeout(200)  # the browser forwards node clicks at most every 50 ms
    click_pixel(page, console, client, tuple(np.add(first, direction * 60)))
    planned = wait_for(lambda: console.state.planned, what="the planned action")
    assert np.allclose(planned.start, first, atol=2.0)
    assert np.allclose(
        np.subtract(planned.end, planned.start), direction * console.engine.config.stretch_px, atol=4.0
    )
    assert console.state.second is not None  # the second click is marked too
    page.keyboard.press("Enter")  # the documented shortcut for Execute
    wait_for(lambda: len(steps_of(console)) == 2, timeout=30, what="step 1 in the session log")
    step = steps_of(console)[1]
    assert step["policy"] == "human"
    assert np.allclose(step["action"]["pixels"]["start"], first, atol=2.0)
    assert (console.engine.trial.folder / step["frame"]).is_file()
    assert step["coverage"] != steps_of(console)[0]["coverage"]
    wait_for(
        lambda: console.state.pending is None and console.state.planned is None and not console.engine.busy,
        what="the clicks cleared after the step",
    )
    page.close()


def cloth_centroid(image: np.ndarray) -> tuple[float, float]:
    """Centre of the cloth as the product segments it (every seed has its own fabric and print, so
    no fixed colour test finds it on the JPEG shown on screen and on the frame alike)."""
    ys, xs = np.nonzero(segment_cloth(image))
    return xs.mean(), ys.mean()


def close_toasts(page) -> None:
    """Close the browser's own toasts (software WebGL) that cover part of the image; one may close
    by itself between being found and being clicked, which is no failure."""
    toasts = page.locator("button.mantine-Notification-closeButton")
    while toasts.count():
        try:
            toasts.first.click(timeout=2000)
        except PlaywrightTimeout:
            pass


def settled_canvas(page) -> tuple[dict, np.ndarray]:
    """The canvas's box and pixels once what it shows has stopped changing: two shots 300 ms apart
    that agree. On a loaded machine the last frame can take seconds to be decoded and drawn, and
    a fixed wait photographed the previous one."""
    previous = None
    while True:  # bounded by the per-test timeout
        canvas = page.locator("canvas").first
        box, shot = canvas.bounding_box(), canvas.screenshot()
        if previous == (box, shot):
            return box, cv2.imdecode(np.frombuffer(shot, np.uint8), cv2.IMREAD_COLOR)
        previous = (box, shot)
        page.wait_for_timeout(300)


@pytest.mark.parametrize("size", [(1100, 700)])
def test_clicking_the_visible_centre_of_the_cloth_lands_on_its_centre(browser, console, size):
    page, client = open_page(browser, console, *size)
    take_control(page, console, client)
    start_trial(page, console)
    page.get_by_text("Overlay (this page only)").click()
    for label in LAYER_LABELS:
        page.get_by_label(label).uncheck()
    shown = console.pages.pages[client.client_id]
    wait_for(  # the console has sent this page the new trial's frame with every overlay off
        lambda: shown.last_marks and not any(dict(shown.last_marks[-1]).values()),
        what="the frame without overlays sent",
    )
    close_toasts(page)
    canvas, shot = settled_canvas(page)
    assert canvas["width"] < size[0] - 300  # the image sits beside the docked panel, not under it
    x0, y0 = canvas["x"], canvas["y"]
    x, y = cloth_centroid(shot)
    page.mouse.click(x0 + x, y0 + y)
    pending = wait_for(lambda: console.state.pending, what="the first click")
    centre = cloth_centroid(console.engine.last.frame.image)
    assert np.hypot(pending[0] - centre[0], pending[1] - centre[1]) < 6.0  # JPEG, scaled on screen
    page.keyboard.press("Escape")  # the documented shortcut: forget the clicks
    wait_for(lambda: console.state.pending is None, what="Esc to cancel the click")
    page.mouse.move(x0 + x, y0 + y)
    page.mouse.down()
    page.mouse.move(x0 + x + 150, y0 + y + 80, steps=8)  # a drag orbits viser's camera ...
    page.mouse.up()
    page.keyboard.press("ArrowLeft")  # ... and the arrow keys rotate it
    height = client.camera.position[2]
    page.mouse.move(x0 + x, y0 + y)  # back over the image (the drag may have ended over the panel)
    page.mouse.wheel(0, -200)  # a zoom after them: its update reaches the server after theirs
    wait_for(  # ... but the view stays straight down (pan and zoom only)
        lambda: is_flat(client.camera) and abs(client.camera.position[2] - height) > 1e-3,
        what=f"the zoomed view straight down (camera {client.camera.position}, {client.camera.look_at})",
    )
    page.close()


def test_an_observer_cannot_change_settings_or_move_the_robot_and_sees_why(browser, console):
    controller, controller_client = open_page(browser, console)
    take_control(controller, console, controller_client)
    if console.engine.trial is None:
        start_trial(controller, console)
    observer, observer_client = open_page(browser, console)
    assert controller.get_by_text("You have control").is_visible()
    assert observer.get_by_text(f"Observing — client {controller_client.client_id} has control").is_visible()
    for name in ("Execute", START, "Release control"):
        assert observer.get_by_role("button", name=name).is_disabled()
    for label in ("Seed", "Stretch (cm)", "Max steps", "Stop at rC >"):
        assert observer.get_by_label(label).is_disabled()
    steps = console.engine.trial.steps
    click_pixel(observer, console, observer_client, console.engine.last.result.operation_point)
    observer.get_by_text("you are observing").first.wait_for(timeout=10_000)  # the observer is told ...
    assert console.state.pending is None  # (the refusal comes from the click's own handler)
    assert controller.get_by_text("you are observing").count() == 0  # ... the controller is not
    assert console.engine.trial.steps == steps and console.control.holds(controller_client.client_id)
    observer.close()
    controller.close()


def test_estop_during_a_push_flags_the_step_blocks_start_and_tells_everyone(browser, console):
    controller, client = open_page(browser, console)
    take_control(controller, console, client)
    console.state.settings.stretch_cm = 24.0  # a long drag: the e-stop lands while it runs
    start_trial(controller, console)
    observer, _ = open_page(browser, console)
    result = console.engine.last.result
    start = np.array(result.operation_point)
    inward = (np.array(result.com) - start) / np.linalg.norm(np.array(result.com) - start)
    click_pixel(controller, console, client, tuple(start))
    wait_for(lambda: console.state.pending, what="first click")
    controller.wait_for_timeout(200)
    click_pixel(
        controller, console, client, tuple(start + inward * 60)
    )  # across the cloth: stays on the table
    wait_for(lambda: console.state.planned, what="the plan")
    controller.get_by_role("button", name="Execute").click()
    wait_for(lambda: console.state.moving_since is not None, what="the push under way")
    observer.get_by_role("button", name="E-STOP", exact=True).click()  # anyone may
    wait_for(lambda: len(steps_of(console)) == 2, timeout=30, what="the interrupted step")
    step = steps_of(console)[1]
    assert step["estopped"] is True and "e-stop" in step["robot"]["message"]
    for page in (controller, observer):
        page.get_by_text("E-STOP ENGAGED").first.wait_for(timeout=5000)
        page.get_by_text("pressed the e-stop").first.wait_for(timeout=5000)  # the (sticky) toast, every page
    assert "E-STOPPED" in console.state.rows[-1]
    save_shot(controller, "estop-mid-drag-controller-1280x800")
    save_shot(observer, "estop-mid-drag-observer-1280x800")
    wait_for(lambda: controller.get_by_role("button", name=START).is_disabled(), what="Start disabled")
    with pytest.raises(Exception, match="e-stop is engaged"):
        console.start_trial(type("Event", (), {"client": None, "client_id": client.client_id})())
    controller.get_by_role("button", name="Release e-stop / recover").click()
    wait_for(lambda: not console.rig.robot.estopped(), what="the e-stop released")
    observer.close()
    controller.close()


def choose_actor(page, actor):
    page.get_by_label("Actor").click()
    page.get_by_role("option", name=actor, exact=True).click()


def test_mword_auto_run_runs_to_the_stop_rule_and_the_plot_counts_steps(browser, console):
    page, client = open_page(browser, console)
    take_control(page, console, client)
    choose_actor(page, "mword")
    wait_for(lambda: console.state.settings.actor == "mword", what="the actor set")
    start_trial(page, console)
    page.get_by_label("Auto-run policy").check()
    expect(page.get_by_text("moving ").first).to_be_visible(timeout=10_000)  # the robot state, live
    assert (
        page.get_by_role("button", name="Execute").is_disabled()
        and page.get_by_role("button", name=START).is_disabled()
    )
    wait_for(
        lambda: console.engine.trial.stop is not None and not console.engine.busy,
        timeout=60,
        what="the stop rule",
    )
    steps = steps_of(console)
    assert len(steps) - 1 <= 2 and all(s["policy"] == "mword" for s in steps[1:])
    assert not console.state.auto_run
    expect(page.get_by_label("Auto-run policy")).not_to_be_checked()
    panel = console.pages.pages[client.client_id].panel
    x = panel.plot.data[0]
    assert np.array_equal(x, np.arange(len(x))) and len(x) >= 3
    assert np.allclose(panel.plot.data[1][: len(steps)], [s["relative_coverage"] for s in steps])
    page.close()


def test_closing_the_controllers_page_mid_auto_run_ends_it(browser, console):
    page, client = open_page(browser, console)
    take_control(page, console, client)
    choose_actor(page, "mword")
    wait_for(lambda: console.state.settings.actor == "mword", what="the actor set")
    console.state.settings.max_steps = 8
    console.state.settings.task = "hard"  # mWORD takes all 8 steps on hard seed 0: no stop rule within reach
    start_trial(page, console)
    page.get_by_label("Auto-run policy").check()
    wait_for(lambda: console.engine.trial.steps >= 1, timeout=30, what="the first auto step")
    page.close()
    wait_for(
        lambda: console.control.holder is None and not console.state.auto_run,
        timeout=10,
        what="control lost and auto-run off",
    )
    at_loss = console.engine.trial.steps
    wait_for(lambda: not console.engine.busy, timeout=30, what="the push in flight to end")
    assert console.engine.trial.steps <= at_loss + 1  # only the push already under way finished
    assert console.engine.trial.stop is None  # it did not run on to the stop rule


def test_the_pinned_header_keeps_estop_in_view_when_scrolled_at_1100x700(browser, console):
    page, client = open_page(browser, console, 1100, 700)
    take_control(page, console, client)
    start = page.get_by_role("button", name=START)
    before = start.bounding_box()
    page.get_by_text("Overlay (this page only)").scroll_into_view_if_needed()  # the panel's far end
    page.get_by_text("Overlay (this page only)").click()  # open: the panel grows further
    page.get_by_text("Heatmap: wrinkle").scroll_into_view_if_needed()
    after = start.bounding_box()
    assert after is None or after["y"] < before["y"] - 100  # the control panel did scroll
    estop = page.get_by_role("button", name="E-STOP", exact=True)
    expect(estop).to_be_in_viewport()
    expect(page.get_by_text("You have control")).to_be_in_viewport()
    expect(page.get_by_text(f"You are client {client.client_id}")).to_be_in_viewport()  # the strip
    save_shot(page, "pinned-header-scrolled-1100x700")
    estop.click()
    wait_for(lambda: console.rig.robot.estopped(), what="the e-stop from the pinned button")
    release = page.get_by_role("button", name="Release e-stop / recover")
    expect(release).to_be_in_viewport()
    release.click()
    wait_for(lambda: not console.rig.robot.estopped(), what="the e-stop released")
    expect(page.get_by_text("You have control")).to_be_visible()  # the banner is back from red
    page.keyboard.press("s")  # the documented shortcut, with no field focused
    wait_for(lambda: console.rig.robot.estopped(), what="the e-stop from the S key")
    page.close()


def out_of_reach_plan(console):
    """A plan from the cloth's edge straight outward that the robot's guard refuses even shortened
    (the product's own check picks it, so the test holds on any seed's cloth)."""
    from app.actions import PixelAction
    from app.reach import check_plan

    observation, rig = console.engine.last, console.rig
    ys, xs = np.nonzero(observation.result.mask)
    centre = np.array([xs.mean(), ys.mean()])
    for index in (np.argmin(xs), np.argmax(xs), np.argmin(ys), np.argmax(ys)):
        edge = np.array([xs[index], ys[index]], float)
        outward = (edge - centre) / np.linalg.norm(edge - centre)
        start = edge - outward * 8  # just inside the cloth
        second = start + outward * 40
        plan = PixelAction.from_clicks(tuple(start), tuple(second), console.engine.config.stretch_px)
        check = check_plan(plan, observation.frame, rig.table, rig.robot.check_push, 0.5)
        if not check.allowed:
            return tuple(start), tuple(second)
    raise AssertionError("no push outward from the cloth's edge is out of reach at this stretch")


def red_pixels(image: np.ndarray) -> int:
    b, g, r = (image[..., k].astype(int) for k in range(3))
    return int(np.count_nonzero((r > 170) & (g < 100) & (b < 100)))


def test_a_plan_out_of_reach_turns_red_says_why_and_cannot_run(browser, console):
    page, client = open_page(browser, console, 1100, 700)
    take_control(page, console, client)
    console.state.settings.stretch_cm = 50.0  # the longest stretch: outward from the edge, out of reach
    start_trial(page, console)
    start, second = out_of_reach_plan(console)
    off = ~console.engine.last.result.mask
    off[:40], off[-40:], off[:, :40], off[:, -40:] = False, False, False, False  # clear of the corners
    ys, xs = np.nonzero(off)
    click_until(  # off the cloth first: a message that the next click must clear
        page,
        console,
        client,
        (xs[-1], ys[-1]),  # the bottom-right table: toasts stack at the top left, over the image
        lambda: "on the cloth" in console.messages.get(client.client_id, ""),
        "the off-cloth click refused",
    )
    expect(page.get_by_text("must be on the cloth").first).to_be_visible()
    close_toasts(page)
    _, before = settled_canvas(page)
    click_until(page, console, client, start, lambda: console.state.pending, "the first click")
    expect(page.get_by_text("must be on the cloth")).to_have_count(0)  # the old message went with it
    page.wait_for_timeout(200)  # the browser forwards node clicks at most every 50 ms
    click_pixel(page, console, client, second)
    check = wait_for(lambda: console.state.plan_check, what="the plan checked")
    assert not check.allowed
    shown = console.pages.pages[client.client_id]
    wait_for(lambda: shown.last_marks and shown.last_marks[6] is check, what="the red plan sent")
    expect(page.get_by_text("of this push is out").first).to_be_in_viewport()  # the reason, in the header
    expect(page.get_by_role("button", name="Execute")).to_be_disabled()
    close_toasts(page)
    _, after = settled_canvas(page)
    assert red_pixels(after) > red_pixels(before) + 150  # the dashed red line, its cross and label
    steps = console.engine.trial.steps
    page.keyboard.press("Escape")
    expect(page.get_by_text("of this push is out")).to_have_count(0)
    assert console.engine.trial.steps == steps  # nothing moved
    page.close()
