import json
import subprocess
import sys
from pathlib import Path

import cv2

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "static" / "sample_cloth.png"


def mword(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "app.cli", *args], capture_output=True, text=True, cwd=ROOT)


def test_analyze_prints_the_result_as_one_json_object_and_writes_the_overlay(tmp_path):
    out = tmp_path / "overlay.png"
    run = mword("analyze", str(SAMPLE), "--overlay", str(out), "--grid", "12", "--orientations", "8")
    assert run.returncode == 0, run.stderr
    data = json.loads(run.stdout)
    assert "mask" not in data
    assert data["center_block"] == [4, 7]
    assert 0.4 < data["coverage"] < 0.5
    overlay = cv2.imread(str(out))
    assert overlay.shape == (720, 720, 3)
    assert (overlay != cv2.imread(str(SAMPLE))).any()


def test_analyze_with_hsv_bounds(tmp_path):
    run = mword("analyze", str(SAMPLE), "--hsv-lo", "100,100,50", "--hsv-hi", "130,255,255")
    assert run.returncode == 0, run.stderr
    assert 0.4 < json.loads(run.stdout)["coverage"] < 0.5


def test_bad_inputs_give_one_clear_line_and_no_traceback(tmp_path):
    text = tmp_path / "notes.png"
    text.write_text("not an image")
    tiny = tmp_path / "tiny.png"
    cv2.imwrite(str(tiny), cv2.imread(str(SAMPLE))[:50, :50])
    cases = [
        ((str(tmp_path / "missing.png"),), "no such file"),
        ((str(tmp_path),), f"{tmp_path} is a folder; give an image file"),
        ((str(text),), "not a readable image"),
        ((str(tiny),), "too small"),
        ((str(SAMPLE), "--hsv-lo", "1,2"), "both --hsv-lo and --hsv-hi"),
        ((str(SAMPLE), "--hsv-lo", "1,2", "--hsv-hi", "3,4,5"), "three integers"),
    ]
    for args, message in cases:
        run = mword("analyze", *args)
        assert run.returncode == 2, (args, run.stdout)
        assert message in run.stderr
        assert "Traceback" not in run.stderr


def test_hostile_files_and_values_give_one_line_not_a_crash_or_a_hang(tmp_path):
    """Issue 12: a non-UTF-8 file name segfaulted cv2.imread/imwrite, a PNG declaring 30000² pixels
    ate gigabytes, `--orientations 20000` hung and `--overlay out.xyz` was a traceback."""
    import os
    import struct
    import zlib

    odd = os.fsencode(str(tmp_path)) + b"/cloth-\xff\xfe.png"
    with open(odd, "wb") as handle:
        handle.write(SAMPLE.read_bytes())
    overlay = os.fsencode(str(tmp_path)) + b"/overlay-\xff.png"
    run = subprocess.run(
        [sys.executable, "-m", "app.cli", "analyze", odd, "--overlay", overlay], capture_output=True, cwd=ROOT
    )
    assert run.returncode == 0, run.stderr
    assert os.path.getsize(overlay) > 1000

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    bomb = tmp_path / "bomb.png"
    bomb.write_bytes(
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", struct.pack(">IIBBBBB", 30000, 30000, 8, 2, 0, 0, 0))
        + chunk(b"IDAT", zlib.compress(b"\x00" * 1000))
        + chunk(b"IEND", b"")
    )
    cases = [
        ((str(bomb),), "pixels, more than the 50,000,000 this reads"),
        ((str(SAMPLE), "--orientations", "20000"), "orientations must be 2 to 64"),
        ((str(SAMPLE), "--grid", "1000"), "3×3 to 64×64"),
        ((str(SAMPLE), "--overlay", str(tmp_path / "out.xyz")), "cannot write a .xyz image"),
    ]
    for args, message in cases:
        run = mword("analyze", *args)
        assert run.returncode == 2, (args, run.stdout)
        assert message in run.stderr, run.stderr
        assert "Traceback" not in run.stderr
