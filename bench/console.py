"""Console speed in real headless Chromium: frames per second delivered to one and to three
browsers at 720², click-to-callback latency (page click → server callback entry), and the
feedback around a push: Execute clicked → "moving" on screen, push recorded → the status strip
showing the new step (medians).

Frames are counted in each browser as the image messages its websocket receives. Two sources:
- "recorded 30 fps camera": 60 frames of the simulated cloth being pushed, played back at 30 fps
  by the folder camera — the console's own capacity, as with a real 30 fps camera;
- "live sim": the MuJoCo world rendering while the simulated robot keeps pushing, on the same two
  cores as physics and Chromium (viser sends nothing for a frame identical to the last, so a still
  scene would measure the absence of change, not the stream).
Targets (issue "console"): ≥ 20 fps to one browser (the camera gives 30), click < 150 ms median.

    python bench/console.py [--seconds 6] [--clicks 20] [--pushes 5]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

if not __package__:  # run as a script: keep bench/ from shadowing the project's packages
    sys.path[0] = str(Path(__file__).resolve().parents[1])

from robot.sim.gl import choose_gl_backend

choose_gl_backend()  # before mujoco is imported: it reads MUJOCO_GL once

import cv2
import numpy as np
from playwright.sync_api import sync_playwright

from app.console import Console
from app.engine import StopRule, TrialConfig, TrialEngine, TrialState
from robot.folder_camera import FolderCamera, FolderCameraConfig
from robot.live import LiveCamera, with_live_camera
from robot.protocols import Push, TargetRefused
from robot.rig import Rig
from robot.sim.rig import open_sim_rig
from tests.headless import CHROMIUM, FLAGS, pixel_to_page, wait_for

IMAGE_MESSAGE_BYTES = 5_000  # a 720² JPEG is 20–60 kB; GUI and state messages are far smaller


def open_pages(browser, console: Console, count: int):
    pages, counters = [], []
    for _ in range(count):
        before = set(console.pages.pages)
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        counter: dict[str, int] = {"frames": 0}

        def on_socket(socket, counter=counter):
            socket.on(
                "framereceived",
                lambda payload, counter=counter: counter.__setitem__(
                    "frames", counter["frames"] + (len(payload) > IMAGE_MESSAGE_BYTES)
                ),
            )

        page.on("websocket", on_socket)
        page.goto(f"http://127.0.0.1:{console.server.get_port()}")

        def new_pages(before: set[int] = before) -> list[int]:
            return sorted(set(console.pages.pages) - before)

        new = wait_for(new_pages, what="client")
        page.locator("canvas").first.wait_for()
        pages.append((page, console.pages.pages[new[0]].client))  # type: ignore[index]
        counters.append(counter)
    return pages, counters


def measure_fps(pages, counters, seconds: float) -> list[float]:
    for page, _ in pages:
        page.wait_for_timeout(1500)
    start = [c["frames"] for c in counters]
    began = time.monotonic()
    while time.monotonic() - began < seconds:
        for page, _ in pages:
            page.wait_for_timeout(50)  # let Playwright dispatch websocket events
    elapsed = time.monotonic() - began
    return [(c["frames"] - s) / elapsed for c, s in zip(counters, start, strict=True)]


def keep_pushing(backend, moving: threading.Event) -> None:
    """Random pushes on the cloth, one after another, so every camera frame differs."""
    world, rng = backend.world, np.random.default_rng(0)
    while moving.is_set():
        point = world.cloth_vertices()[rng.integers(world.config.grid**2)].copy()
        point[2] = backend.table.finger_center_z
        angle = rng.uniform(0, 2 * np.pi)
        try:
            backend.robot.push(Push.of(point, (np.cos(angle), np.sin(angle)), 0.08))
        except TargetRefused:
            continue


def record_frames(folder: Path, count: int) -> None:
    """Frames of the simulated cloth while a push runs: every one differs from the last."""
    backend = open_sim_rig()
    assert backend.tasks is not None
    backend.tasks.load("easy", 0)
    moving = threading.Event()
    moving.set()
    pusher = threading.Thread(target=keep_pushing, args=(backend, moving), daemon=True)
    pusher.start()
    for i in range(count):
        cv2.imwrite(str(folder / f"{i:04d}.png"), backend.camera.read().image)
        time.sleep(0.03)
    moving.clear()
    pusher.join()
    backend.close()


def until_visible(page, text: str, timeout: float = 30.0) -> float:
    """perf_counter when `text` is first visible on the page (polled every few ms)."""
    deadline = time.perf_counter() + timeout
    locator = page.get_by_text(text).first
    while time.perf_counter() < deadline:
        if locator.is_visible():
            return time.perf_counter()
        page.wait_for_timeout(5)
    raise AssertionError(f"{text!r} never appeared")


def measure_pushes(console: Console, page, pushes: int) -> tuple[list[float], list[float]]:
    """Execute → "moving" on screen; the step recorded (engine) → "Step k of" on screen."""
    to_moving, to_status = [], []
    engine = console.engine
    for _ in range(pushes):
        wait_for(
            lambda: not console.engine.busy and console.state.proposal is not None,
            timeout=60,
            what="a proposal",
        )
        trial = engine.trial
        assert trial is not None
        if trial.stop is not None:
            print(f"Execute feedback: {trial.policy} trial stopped after {trial.steps} steps ({trial.stop})")
            break
        steps = trial.steps
        box = page.get_by_role("button", name="Execute").bounding_box()
        # A plain mouse click, as a person's: Playwright's locator click first waits ~0.4 s for the
        # button to be "stable" while software WebGL redraws the page.
        clicked = time.perf_counter()
        page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
        to_moving.append(until_visible(page, "moving ") - clicked)

        def recorded_at(trial: TrialState = trial, steps: int = steps) -> float | None:
            return time.perf_counter() if trial.steps > steps else None

        recorded = float(wait_for(recorded_at, timeout=60, what="the step recorded"))  # type: ignore[arg-type]
        to_status.append(until_visible(page, f"Step {steps + 1} of") - recorded)
    return to_moving, to_status


def measure(
    backend: Rig,
    live: LiveCamera,
    sessions: Path,
    seconds: float,
    clicks: int,
    moving_world: bool,
    pushes: int = 0,
):
    engine = TrialEngine(backend, TrialConfig(stop=StopRule(max_steps=10_000)), sessions)
    if backend.tasks is None:
        engine.capture_reference()  # a recorded camera: its first frame stands in for the flat cloth
    engine.start_trial("human", "easy" if backend.tasks else None, 0 if backend.tasks else None)
    console = Console(engine, live, "127.0.0.1", 0, "easy", 0, actor="human")
    feedback: tuple[list[float], list[float]] = ([], [])
    moving = threading.Event()
    moving.set()
    pusher = threading.Thread(target=keep_pushing, args=(backend, moving), daemon=True)
    latencies: list[float] = []
    try:
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
            pages, counters = open_pages(browser, console, 3)
            if moving_world:
                pusher.start()
            three = measure_fps(pages, counters, seconds)
            for page, _ in pages[1:]:
                page.close()
            one = measure_fps(pages[:1], counters[:1], seconds)
            moving.clear()
            if moving_world:
                pusher.join()
            page, client = pages[0]
            page.get_by_role("button", name="Take control").click()
            wait_for(lambda: console.control.holds(client.client_id), what="control")
            assert engine.last is not None and engine.last.result is not None
            point = engine.last.result.operation_point
            x, y = pixel_to_page(page, client, point, console.layout)
            for _ in range(clicks):
                with console.lock:
                    console.state.clear_clicks()
                seen = len(console.clicks.log)
                clicked = time.perf_counter()
                page.mouse.click(x, y)
                wait_for(lambda seen=seen: len(console.clicks.log) > seen, what="click callback")  # type: ignore[misc]
                latencies.append(console.clicks.log[-1][0] - clicked)
                page.wait_for_timeout(120)
            if pushes:
                console.state.settings.actor = "mword"
                console.state.settings.max_steps = pushes + 1
                # mWORD flattens easy seed 0 past rC 0.99 in two pushes: only the step budget ends it
                console.state.settings.target_rc = 1.0
                page.get_by_role("button", name="Start trial (reset / crumple)").click()
                feedback = measure_pushes(console, page, pushes)
            browser.close()
    finally:
        console.stop()
        engine.close()
        backend.close()
    return one[0], three, latencies, feedback


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seconds", type=float, default=6.0)
    parser.add_argument("--clicks", type=int, default=20)
    parser.add_argument("--pushes", type=int, default=5, help="Execute feedback samples on the live sim")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as temporary:
        frames = Path(temporary) / "frames"
        frames.mkdir()
        record_frames(frames, 60)
        sim = open_sim_rig()
        recorded, recorded_live = with_live_camera(
            Rig("recorded", FolderCamera(frames, FolderCameraConfig(fps=30)), sim.robot, sim.table)
        )
        rows.append(
            (
                "recorded 30 fps camera",
                *measure(recorded, recorded_live, Path(temporary), args.seconds, args.clicks, False),
            )
        )
        live_sim, live = with_live_camera(open_sim_rig())
        rows.append(
            (
                "live sim (physics + render)",
                *measure(live_sim, live, Path(temporary), args.seconds, args.clicks, True, args.pushes),
            )
        )
    print(
        "720x720 frames, console loop at 30 fps, JPEG q80, headless Chromium (software WebGL), "
        "2 cores, 1400x900 pages"
    )
    for name, one, three, latencies, (to_moving, to_status) in rows:
        print(
            f"{name:28s} fps to one browser {one:5.1f} (target >= 20) | to three: "
            f"{', '.join(f'{f:4.1f}' for f in three)} | click -> callback median "
            f"{statistics.median(latencies) * 1e3:5.1f} ms, max {max(latencies) * 1e3:5.1f} ms (target < 150)"
        )
        if to_moving:
            print(
                f"{'':28s} Execute -> 'moving' on screen median "
                f"{statistics.median(to_moving) * 1e3:5.0f} ms, "
                f"push recorded -> status shows the step median {statistics.median(to_status) * 1e3:5.0f} ms "
                f"({len(to_moving)} pushes)"
            )


if __name__ == "__main__":
    main()
