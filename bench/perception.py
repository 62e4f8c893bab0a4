"""mWORD speed: `perception.analyze` against a literal per-block, per-orientation version.

The literal version is the seed's Algorithm 2 as written: every block of the full-resolution
image filtered with every kernel (cv2.filter2D, quadrature pair, the block cut out with a halo of
half a kernel so its borders see real context rather than reflections), responses summed per
block, then the same outward flip and operation-point rule. Both run here on one core, side by side, on
the test images; the script prints both medians, the ratio, and whether the decisions (centre
block, stretch direction, operation point) agree. It also times `analyze` on a 1280×720 frame
(the RealSense colour size). Targets: 720² ≤ 5 ms and ≥ 20× the literal version; 1280×720 ≤ 8 ms.

    python bench/perception.py [--repeat 30]
"""

from __future__ import annotations

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_name] = "1"  # one core: set before numpy and OpenCV load their thread pools

import argparse
import statistics
import sys
import time
from pathlib import Path

if not __package__:  # run as a script: this file's folder must not shadow the perception package
    sys.path[0] = str(Path(__file__).resolve().parents[1])

import cv2
import numpy as np

from perception import MwordConfig, analyze, segment_cloth
from perception.gabor import complex_kernels
from perception.operation_point import NEIGHBOUR_OFFSETS
from perception.synthetic import RIDGE_CASES, RidgePatch, SyntheticCloth, render

TEST_IMAGES = [
    SyntheticCloth(patches=(RidgePatch(center, angle),), seed=3) for center, angle in RIDGE_CASES
] + [SyntheticCloth(patches=(RidgePatch((450, 270), 30, amplitude=0.15), RidgePatch((270, 450), 100)))]
WIDE_IMAGE = SyntheticCloth(
    size=(720, 1280), cloth_box=(400, 120, 880, 600), patches=(RidgePatch((730, 270), 30),)
)


def literal_mword(image: np.ndarray, config: MwordConfig) -> dict:
    """Algorithm 1 + 2 + the operation-point rule, one block and one kernel at a time."""
    mask = segment_cloth(image, config.hsv, config.auto_segmentation)
    ys, xs = np.nonzero(mask)
    com = (xs.mean(), ys.mean())
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY).astype(np.float32)
    grey[~mask] = grey[mask].mean()
    margin = int(round(config.margin_px))
    valid = cv2.erode(
        mask.astype(np.uint8),
        cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * margin + 1,) * 2),
        borderType=cv2.BORDER_CONSTANT,
        borderValue=1,
    ).astype(np.float32)
    kernels = complex_kernels(config.gabor, 1.0)
    halo = kernels.shape[1] // 2
    padded = cv2.copyMakeBorder(
        grey, halo, halo, halo, halo, cv2.BORDER_CONSTANT, value=float(grey[mask].mean())
    )
    thetas = config.gabor.thetas()
    rows, cols = config.grid
    height, width = mask.shape
    magnitudes, directions = {}, {}
    for r in range(rows):
        for c in range(cols):
            y0, y1 = round(r * height / rows), round((r + 1) * height / rows)
            x0, x1 = round(c * width / cols), round((c + 1) * width / cols)
            block = padded[y0 : y1 + 2 * halo, x0 : x1 + 2 * halo]
            weight = valid[y0:y1, x0:x1]
            sums = []
            for kernel in kernels:
                re = cv2.filter2D(block, -1, np.ascontiguousarray(kernel.real))[halo:-halo, halo:-halo]
                im = cv2.filter2D(block, -1, np.ascontiguousarray(kernel.imag))[halo:-halo, halo:-halo]
                sums.append(float((np.sqrt(re * re + im * im) * weight).sum()) / weight.size)
            i = int(np.argmax(sums))
            d = np.array([np.cos(thetas[i]), np.sin(thetas[i])])
            center = np.array([(c + 0.5) * width / cols, (r + 0.5) * height / rows])
            if np.dot(center - com, d) < 0:
                d = -d
            magnitudes[r, c], directions[r, c] = max(sums) - min(sums), d
    best = max(magnitudes, key=lambda rc: (magnitudes[rc], -rc[0], -rc[1]))
    a = np.array([(best[1] + 0.5) * width / cols, (best[0] + 0.5) * height / rows]) - com
    options = []
    for dr, dc in NEIGHBOUR_OFFSETS:
        r, c = best[0] + dr, best[1] + dc
        if (r, c) in magnitudes and np.dot(a, [dc * width / cols, dr * height / rows]) >= 0:
            if (
                mask[
                    round(r * height / rows) : round((r + 1) * height / rows),
                    round(c * width / cols) : round((c + 1) * width / cols),
                ].mean()
                >= config.min_cloth_fraction
            ):
                options.append((magnitudes[r, c], np.dot(a, [dc * width / cols, dr * height / rows]), r, c))
    tolerance = config.operation_tie_fraction * magnitudes[best]
    lowest = min((m for m, *_ in options), default=0.0)
    near = [(-alignment, r, c) for m, alignment, r, c in options if m <= lowest + tolerance]
    operation = min(near)[1:] if near else best
    return {"center_block": best, "direction": directions[best], "operation_block": tuple(operation)}


def median_ms(function, repeat: int) -> tuple[float, float]:
    """Median (wall, CPU) milliseconds per call. On a machine shared with other work the wall time
    includes waiting for the core; this thread's CPU time does not, so both are printed."""
    wall, cpu = [], []
    for _ in range(repeat):
        start, start_cpu = time.perf_counter(), time.thread_time()
        function()
        wall.append((time.perf_counter() - start) * 1e3)
        cpu.append((time.thread_time() - start_cpu) * 1e3)
    return statistics.median(wall), statistics.median(cpu)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--repeat", type=int, default=30)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    config = MwordConfig()
    images = [render(spec) for spec in TEST_IMAGES]
    agree = 0
    for image in images:
        fast, literal = analyze(image, config), literal_mword(image, config)
        same = (
            fast.center_block == literal["center_block"]
            and np.allclose(fast.stretch_direction, literal["direction"], atol=1e-6)
            and fast.operation_block == literal["operation_block"]
        )
        agree += same
        if not same:
            print(
                f"decisions differ: fast {fast.center_block} {fast.stretch_direction} {fast.operation_block}"
                f" literal {literal}"
            )
    analyze(images[0], config)  # warm the kernel-spectrum cache
    fast_ms = median_ms(lambda: analyze(images[0], config), args.repeat)
    literal_ms = median_ms(lambda: literal_mword(images[0], config), max(3, args.repeat // 6))
    wide = render(WIDE_IMAGE)
    analyze(wide, config)
    wide_ms = median_ms(lambda: analyze(wide, config), args.repeat)
    print(
        f"{config.grid[0]}x{config.grid[1]} blocks, {config.gabor.orientations} orientations, "
        f"1 core (cv2 threads {cv2.getNumThreads()}); medians, wall / CPU ms"
    )
    print(
        f"720x720   analyze {fast_ms[0]:7.2f} / {fast_ms[1]:7.2f}   "
        f"literal per-block {literal_ms[0]:8.2f} / {literal_ms[1]:8.2f}"
    )
    print(
        f"          speed-up {literal_ms[0] / fast_ms[0]:6.1f}x wall, {literal_ms[1] / fast_ms[1]:6.1f}x CPU"
        "   targets: analyze <= 5 ms, speed-up >= 20x"
    )
    print(f"1280x720  analyze {wide_ms[0]:7.2f} / {wide_ms[1]:7.2f}   target <= 8 ms")
    print(f"same decisions on {agree}/{len(images)} test images")


if __name__ == "__main__":
    main()
