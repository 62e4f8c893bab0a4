"""No silent waits: `mword serve` says where it is before the first task is built, and a build's
steps (done of total, time left) reach the terminal and every page's status."""

import os
import queue
import signal
import subprocess
import sys
import threading
from pathlib import Path

from robot.progress import BuildProgress, StepCounter

from .browser import RawClient
from .test_console_parts import free_port

ROOT = Path(__file__).resolve().parents[1]


def test_a_counter_reports_each_step_and_a_time_left_at_the_pace_so_far():
    heard: list[BuildProgress] = []
    counter = StepCounter("easy seed 3", 6, heard.append)
    counter.advance()
    counter.advance(0)  # nothing done: nothing said
    counter.advance(2)
    counter.finish()
    assert [p.done for p in heard] == [0, 1, 3, 6] and {p.total for p in heard} == {6}
    assert heard[0].eta_s is None and "estimating time left" in heard[0].line()
    assert BuildProgress("easy seed 3", 2, 6, 10.0).eta_s == 20.0
    assert BuildProgress("easy seed 3", 2, 6, 10.0).line() == (
        "building easy seed 3: step 2 of 6, 10 s so far, about 20 s left"
    )


def lines_of(stream) -> "queue.Queue[str | None]":
    """The stream's lines as they come (None at its end), read on a thread so a wait never blocks."""
    lines: queue.Queue[str | None] = queue.Queue()

    def read() -> None:
        for line in stream:
            lines.put(line)
        lines.put(None)

    threading.Thread(target=read, daemon=True).start()
    return lines


def next_line(lines: "queue.Queue[str | None]", seen: list[str], wanted: str) -> str:
    while (line := lines.get(timeout=300)) is not None:
        seen.append(line)
        if wanted in line:
            return line
    raise AssertionError(f"no line with {wanted!r} before the process ended:\n{''.join(seen)}")


def drain(lines: "queue.Queue[str | None]", seen: list[str], server: subprocess.Popen) -> None:
    """Read the server's last lines until it closes stderr; if it has not within 120 s, make it
    print every thread's stack (faulthandler on SIGABRT) and fail with what it said."""
    try:
        while (line := lines.get(timeout=120)) is not None:
            seen.append(line)
    except queue.Empty:
        server.send_signal(signal.SIGABRT)
        try:
            while (line := lines.get(timeout=10)) is not None:
                seen.append(line)
        except queue.Empty:
            pass
        raise AssertionError("serve did not exit 120 s after Ctrl-C:\n" + "".join(seen)) from None


def test_serve_prints_its_address_first_then_builds_with_progress_on_the_terminal_and_the_page(tmp_path):
    """On an empty task cache (a first run): the address comes before the build's steps, a page
    connected meanwhile shows the build's step count in its status, and Ctrl-C mid-build ends
    the process at the build's next step, cleanly."""
    port = free_port()
    env = {**os.environ, "MWORD_CACHE": str(tmp_path / "cache")}
    server = subprocess.Popen(
        # -X faulthandler: a server that does not exit is made to print where each thread is
        [sys.executable, "-X", "faulthandler", "-m", "app.cli", "serve", "--port", str(port)]
        + ["--sessions", str(tmp_path)],
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        env=env,
        start_new_session=True,
        # A shell's background job ignores SIGINT and Python keeps an inherited SIG_IGN: give the
        # server the default disposition a terminal gives it, however pytest itself was started.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    seen: list[str] = []
    try:
        lines = lines_of(server.stderr)
        address = next_line(lines, seen, "Ctrl-C")
        assert f"http://127.0.0.1:{port}/" in address
        assert not [line for line in seen if "building" in line or "task ready" in line], seen
        next_line(lines, seen, "building easy seed 0: step 1 of 15")
        client = RawClient(port)
        shown = next(
            str(message) for message in client.messages() if "Wait: building the task (step " in str(message)
        )
        assert " of 15, " in shown and " s so far" in shown
        client.close()
        server.send_signal(signal.SIGINT)
        drain(lines, seen, server)
        server.wait(timeout=60)
    finally:
        server.kill()
    said = "".join(seen)
    assert server.returncode == 0 and "Traceback" not in said, said
    assert "task ready" not in said  # abandoned, not finished first
