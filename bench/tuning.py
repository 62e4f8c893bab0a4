"""How fast the console's tuning preview follows a dragged slider (target: ≥ 10 updates per second).

A thread plays a slider being dragged: it sends a new setting `--events` times a second (grid,
orientations and λ in turn, as a person sweeping them would) to the console's own `Preview`,
whose publisher encodes the picture as JPEG once per page, as viser does for each page's image.
Printed: previews shown per second while the slider moves, the median wall time to analyse and
draw one and the process's CPU time per preview (on a shared machine the wall time includes
waiting for a core), and how long after the last event its picture was ready (what the operator waits for when
the drag stops). On the 720² sim frame and on a 1280×720 frame (the RealSense colour size).

    python bench/tuning.py [--seconds 4] [--events 60] [--pages 2]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import threading
import time
from pathlib import Path

if not __package__:  # run as a script: this file's folder must not shadow the perception package
    sys.path[0] = str(Path(__file__).resolve().parents[1])

import cv2
import numpy as np

from app.console.tuning import Preview, PreviewImage
from perception import MwordConfig
from perception.gabor import GaborConfig
from perception.synthetic import RidgePatch, SyntheticCloth, render

ROOT = Path(__file__).resolve().parents[1]
WIDE_IMAGE = SyntheticCloth(
    size=(720, 1280), cloth_box=(400, 120, 880, 600), patches=(RidgePatch((730, 270), 30),)
)


def sweep(index: int) -> MwordConfig:
    """The index-th setting of a drag: grid, orientations and λ each swept in turn."""
    kind, step = divmod(index, 12)
    kind %= 3
    if kind == 0:
        return MwordConfig(grid=(6 + step, 12))
    if kind == 1:
        return MwordConfig(gabor=GaborConfig(orientations=4 + step))
    return MwordConfig(gabor=GaborConfig(wavelength=14.0 + step))


def measure(image: np.ndarray, seconds: float, events: float, pages: int) -> str:
    shown: list[tuple[float, MwordConfig, float]] = []  # (when, config, draw seconds)
    last_config: list[MwordConfig] = []
    done = threading.Event()

    def publish(preview: PreviewImage) -> None:
        for _ in range(pages):  # viser encodes the image for each page's handle
            cv2.imencode(".jpg", preview.image)
        shown.append((time.perf_counter(), preview.config, preview.seconds))
        if last_config and preview.config == last_config[0]:
            done.set()

    preview = Preview(lambda: image, publish, MwordConfig())
    try:
        began, began_cpu = time.perf_counter(), time.process_time()
        index = 0
        while time.perf_counter() - began < seconds:
            preview.want(sweep(index))
            index += 1
            time.sleep(max(0.0, began + index / events - time.perf_counter()))
        ended, cpu = time.perf_counter(), time.process_time() - began_cpu
        final = MwordConfig(grid=(5, 5))
        last_config.append(final)
        preview.want(final)
        if not done.wait(timeout=30):
            return "the last setting was never shown"
        settled = next(when for when, config, _ in shown if config == final) - ended
    finally:
        preview.stop()
    during = [entry for entry in shown if began <= entry[0] <= ended]
    rate = len(during) / (ended - began)
    draw_ms = statistics.median(s for _, _, s in shown) * 1e3
    cpu_ms = cpu / max(1, len(during)) * 1e3
    return (
        f"{rate:5.1f} previews/s while {events:g} slider events/s arrive ({index} sent, "
        f"{len(during)} shown); draw median {draw_ms:5.1f} ms wall, {cpu_ms:5.1f} ms CPU per preview "
        f"(all threads); last value shown {settled * 1e3:5.0f} ms after it was sent   target >= 10/s"
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seconds", type=float, default=4.0)
    parser.add_argument("--events", type=float, default=60.0)
    parser.add_argument("--pages", type=int, default=2)
    args = parser.parse_args()
    square = cv2.imread(str(ROOT / "static" / "sample_cloth.png"))
    assert square is not None, "static/sample_cloth.png is missing"
    print(f"tuning preview, {args.pages} pages, cv2 threads {cv2.getNumThreads()}")
    print(f"720x720   {measure(square, args.seconds, args.events, args.pages)}")
    print(f"1280x720  {measure(render(WIDE_IMAGE), args.seconds, args.events, args.pages)}")


if __name__ == "__main__":
    main()
