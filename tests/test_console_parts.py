"""The console's parts without a browser: status wording, settings validation, the control lock
and action slot, the worker dropping queued work, the heatmap's fixed scale, the CLI's host and
port rules."""

import socket
import threading
import time

import numpy as np
import pytest
from websockets.datastructures import Headers
from websockets.http11 import Request, Response

from app.cli import main
from app.console.control import BadMessage, ControlLock
from app.console.gate import Gate, access_token, is_loopback
from app.console.settings import TrialSettings
from app.console.status import StatusFacts, banner, strip
from app.console.worker import Worker
from app.engine import BusyGate, EngineBusy, Ticket
from app.records import Stop, StopCode
from perception.errors import ConfigError
from perception.overlay import HEATMAP_FULL_SCALE, heatmap_image


def facts(**changes):
    base = dict(
        viewer=1,
        controller=1,
        robot="idle",
        moving_s=None,
        busy=None,
        actor="human",
        step=3,
        max_steps=8,
        relative=0.84,
        target=0.99,
        stop=None,
        estop=False,
        stage="first",
        message=None,
    )
    return StatusFacts(**{**base, **changes})


def test_the_strip_says_step_of_budget_rc_to_target_and_moving_time():
    text = strip(facts(moving_s=1.44))
    assert "Step 3 of 8" in text and "rC 0.840 → target 0.990" in text and "moving 1.4 s" in text
    assert "Click the operation point" in strip(facts())


def test_the_stop_reason_is_one_short_line():
    text = strip(
        facts(
            stop=Stop(
                StopCode.REFUSED,
                "mword could not act: the push would leave the workspace at (0.71, 0.12) "
                "by 0.030 m, the limit is 0.68 m along x",
            )
        )
    )
    stopped = [line for line in text.split("\n") if "Stopped" in line]
    assert len(stopped) == 1 and len(stopped[0]) < 60


def test_the_banner_and_strip_name_the_participant_instead_of_the_client():
    named = facts(controller_name="participant B")
    assert "You are participant B" in strip(named) and "client" not in strip(named)
    assert "Observing — participant B has control" in banner(facts(viewer=2, controller_name="participant B"))
    assert "You are client 2" in strip(facts(viewer=2, controller_name="participant B"))
    assert "Blind arm" in strip(facts(blind=True))


def test_after_a_pair_arm_the_hint_names_the_pair_button_and_the_next_arm():
    stopped = Stop(StopCode.STEP_LIMIT, "")
    after_one = strip(facts(stage="pair_next", pair_next="arm 2, mword", stop=stopped))
    assert "Start pair / next arm" in after_one and "arm 2, mword" in after_one
    assert "Start trial** begins" not in after_one
    assert "both arms" in strip(facts(stage="pair_done", stop=stopped))


def test_the_banner_says_who_has_control_and_the_estop_comes_first():
    assert "You have control" in banner(facts())
    assert "Observing — client 1 has control" in banner(facts(viewer=2))
    assert "nobody has control" in banner(facts(controller=None))
    assert "E-STOP ENGAGED" in banner(facts(estop=True, viewer=2))


@pytest.mark.parametrize(
    "name, value",
    [
        ("seed", -1),
        ("seed", 1.5),
        ("stretch_cm", float("nan")),
        ("stretch_cm", 1e6),
        ("max_steps", True),
        ("task", 5),
        ("task", "medium"),
        ("actor", "robot"),
        ("target_rc", "0.9"),
        ("participant", "<b>B</b>"),
        ("cloth", 3),
        ("assisted", "yes"),
        ("replicate", 0),
    ],
)
def test_settings_refuse_bad_values_and_keep_the_old_one(name, value):
    settings = TrialSettings("human", "easy", 1, 90.0, 8, 0.99)
    before = settings.values()
    with pytest.raises(BadMessage, match=name):
        settings.set(name, value, ("human", "mword"))
    assert settings.values() == before


def test_losing_control_runs_the_stop_hooks_once_and_only_for_the_holder():
    lock, calls = ControlLock(), []
    lock.on_stop.append(calls.append)
    lock.take(3)
    with pytest.raises(Exception, match="client 3 has control"):
        lock.take(4)
    lock.lose(4, "not the holder")
    assert calls == [] and lock.holds(3)
    lock.lose(3, "disconnected")
    assert lock.holder is None and len(calls) == 1 and "disconnected" in calls[0]


def test_the_busy_gate_is_claimed_once_and_only_its_ticket_releases_it():
    gate = BusyGate()
    ticket = gate.claim("pushing")
    with pytest.raises(EngineBusy, match="pushing"):
        gate.claim("pushing")
    with gate.held("pushing", ticket):  # the holder passes its ticket: no second claim
        assert gate.what == "pushing"
    with pytest.raises(RuntimeError, match="not the current one"):
        gate.release(Ticket("forged"))
    gate.release(ticket)
    with pytest.raises(RuntimeError, match="already released"), gate.held("again", ticket):
        pass
    assert gate.what is None
    gate.release(gate.claim("again"))


def test_the_worker_refuses_a_second_action_and_drop_cancels_the_queued_one():
    started, release, finished = threading.Event(), threading.Event(), threading.Event()
    gate = BusyGate()
    worker = Worker(gate, lambda *args: None, finished.set)
    try:
        worker.submit("first", lambda ticket: (started.set(), release.wait(5)), None)
        started.wait(5)
        with pytest.raises(EngineBusy):
            worker.submit("second", lambda ticket: None, None)
        assert not worker.drop()  # a running action is not dropped (the e-stop stops the robot)
        release.set()
        assert finished.wait(5) and gate.what is None
    finally:
        worker.shutdown()


class FakeResult:
    def __init__(self, magnitude):
        self.magnitude = np.asarray(magnitude, float)
        self.image_size = (40, 40)


def test_the_heatmap_scale_is_fixed_so_a_flat_cloth_looks_flat():
    flat = heatmap_image(FakeResult(np.full((4, 4), 0.06)))[1]
    assert flat.max() == 0.0  # no tint at all, although 0.06 is this frame's peak
    wrinkled = heatmap_image(FakeResult(np.full((4, 4), HEATMAP_FULL_SCALE / 2)))[1]
    strong = heatmap_image(FakeResult(np.full((4, 4), HEATMAP_FULL_SCALE * 3)))[1]
    assert 0 < wrinkled.max() < strong.max()


def request(path="/", **headers):
    return Request(path, Headers({"Host": "127.0.0.1:8080", **headers}))


def test_the_gate_checks_origin_host_and_token():
    gate = Gate(8080, None, loopback=True)
    assert isinstance(gate.check(request(Upgrade="websocket", Origin="http://evil.example")), Response)
    assert not isinstance(gate.check(request(Upgrade="websocket", Origin="http://127.0.0.1:8080")), Response)
    assert isinstance(gate.check(Request("/", Headers({"Host": "rebound.example:8080"}))), Response)
    remote = Gate(8080, "tok", loopback=False)
    assert isinstance(remote.check(request("/")), Response)
    assert remote.check(request("/tok/?x=1")).path == "/?x=1"


def test_a_remote_host_needs_the_flag_and_gets_a_token():
    assert is_loopback("127.0.0.1") and is_loopback("::1") and not is_loopback("0.0.0.0")
    with pytest.raises(ConfigError, match="anyone on that network"):
        access_token("0.0.0.0", allow_remote=False)
    assert len(access_token("0.0.0.0", allow_remote=True)) >= 16


def test_a_remote_console_warns_and_prints_its_token_url_at_an_address_that_opens(capsys):
    from app.cli import _announce

    other = non_loopback_address()
    if other is None:
        pytest.skip("this machine has no non-loopback IPv4 address to show")
    _announce("mword console", "0.0.0.0", 8080, "tok123")
    err = capsys.readouterr().err
    assert "anyone on that network" in err and f"http://{other}:8080/tok123/" in err  # not 0.0.0.0


def test_viser_prints_no_banner_of_its_own_with_a_url_the_gate_refuses(tmp_path):
    """viser's banner said http://localhost:PORT (no token) for a remote bind: only ours is printed."""
    import subprocess
    import sys

    from .test_bench import write_session

    write_session(tmp_path / "session", [0.3, 0.32])
    command = ["replay", str(tmp_path / "session"), "--host", "0.0.0.0", "--allow-remote", "--port", "0"]
    replay = subprocess.Popen(
        [sys.executable, "-m", "app.cli", *command], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    for line in replay.stderr:
        if "Ctrl-C" in line:
            break
    replay.terminate()
    stdout, _ = replay.communicate(timeout=30)
    assert "localhost" not in stdout and "viser (listening" not in stdout


def test_both_sessions_of_a_pair_carry_its_id_and_their_arm(tmp_path):
    from app.engine import StopRule, TrialConfig, TrialEngine
    from app.pairing import TrialPair
    from app.session import load_session
    from robot.sim.rig import open_sim_rig

    with open_sim_rig() as rig:
        engine = TrialEngine(rig, TrialConfig(stop=StopRule(max_steps=1)), tmp_path)
        pair = TrialPair(engine, "easy", 0, ("human", "mword"))
        pair.next_arm()
        first = engine.trial.folder
        assert not pair.collect_stopped()  # arm 1 is still running: it stays out of the table
        engine.stop_trial(StopCode.STEP_LIMIT, "at its stop rule")
        assert pair.collect_stopped() and [a.actor for a in pair.arms] == ["human"]
        assert pair.next_actor == "mword" and not pair.collect_stopped()  # taken once
        pair.next_arm()
        second = engine.trial.folder
        engine.stop_trial(StopCode.FLAT, "at its stop rule")
        assert pair.collect_stopped() and pair.done and pair.next_actor is None  # no press needed
        assert "| 2 | mword |" in pair.table_markdown()
        engine.close()
    headers = [load_session(folder).header for folder in (first, second)]
    assert headers[0].pair_id == headers[1].pair_id == pair.pair_id
    assert [h.pair_arm for h in headers] == [1, 2]


def test_serve_refuses_a_remote_host_without_the_flag(capsys):
    assert main(["serve", "--host", "0.0.0.0"]) == 2
    assert "--allow-remote" in capsys.readouterr().err


def test_serve_refuses_a_busy_port_naming_it(capsys):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(["serve", "--port", str(port)]) == 2
    assert f"port {port} on 127.0.0.1 is in use" in capsys.readouterr().err


def non_loopback_address() -> str | None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.connect(("192.0.2.1", 9))  # no packet is sent; this picks the outgoing interface
        except OSError:
            return None
        address = probe.getsockname()[0]
    return None if address.startswith("127.") else address


def test_serve_binds_loopback_by_default(tmp_path):
    """The real command: reachable on 127.0.0.1, not on the machine's other address."""
    import os
    import subprocess
    import sys

    other = non_loopback_address()
    if other is None:
        pytest.skip("this machine has no non-loopback IPv4 address to try")
    with socket.socket() as free:
        free.bind(("127.0.0.1", 0))
        port = free.getsockname()[1]
    server = subprocess.Popen(
        [sys.executable, "-m", "app.cli", "serve", "--port", str(port), "--sessions", str(tmp_path)],
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ},
    )
    try:
        for line in server.stderr:
            if "Ctrl-C" in line:
                break
        assert f"http://127.0.0.1:{port}/" in line
        socket.create_connection(("127.0.0.1", port), timeout=5).close()
        with pytest.raises(OSError):
            socket.create_connection((other, port), timeout=5).close()
    finally:
        server.terminate()
        server.wait(timeout=20)


def free_port() -> int:
    with socket.socket() as free:
        free.bind(("127.0.0.1", 0))
        return free.getsockname()[1]


def start_command(*argv: str):
    """`mword ARGV` in its own process, once it says it serves (its stderr line with Ctrl-C)."""
    import subprocess
    import sys

    process = subprocess.Popen(
        [sys.executable, "-m", "app.cli", *argv], stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    for line in process.stderr:
        if "Ctrl-C" in line:
            return process
    raise AssertionError(f"mword {argv[0]} ended before serving: {process.wait()}")


def wait_until_pressed(client, button: str, enabled: str, tries: int = 10) -> None:
    """Press `button` until the `enabled` button is enabled: a page's buttons reach the client
    before its callbacks are attached, so an early press may go unheard."""
    for _ in range(tries):
        client.press_uuid(button)
        try:
            for message in client.messages(timeout=5):
                if message["type"] == "GuiUpdateMessage" and message["uuid"] == enabled:
                    if message["updates"].get("disabled") is False:
                        return
        except TimeoutError:
            continue
    raise AssertionError(f"pressing {button} never enabled {enabled}")


def test_sigterm_ends_serve_like_ctrl_c_and_the_open_trial_gets_its_outcome(tmp_path):
    import json
    import signal

    from .browser import RawClient

    port = free_port()
    server = start_command("serve", "--port", str(port), "--sessions", str(tmp_path))
    try:
        client = RawClient(port)
        take, start = "Take control", "Start trial (reset / crumple)"
        uuids = client.buttons(take, start)
        wait_until_pressed(client, uuids[take], enabled=uuids[start])
        client.press_uuid(uuids[start])
        deadline = time.monotonic() + 60
        while not [p for p in tmp_path.glob("*/steps.jsonl") if p.read_text().endswith("\n")]:
            assert time.monotonic() < deadline, "no trial started"
            time.sleep(0.1)
        server.send_signal(signal.SIGTERM)
        stderr = server.communicate(timeout=30)[1]
    finally:
        server.kill()
    assert server.returncode == 0 and "Traceback" not in stderr, stderr
    (header,) = tmp_path.glob("*/session.json")
    outcome = json.loads(header.read_text())["outcome"]
    assert outcome["stop"]["code"] == "closed" and outcome["steps"] == 0


def test_sigterm_ends_replay_like_ctrl_c(tmp_path):
    import signal

    from .test_bench import write_session

    write_session(tmp_path / "session", [0.3, 0.32])
    replay = start_command("replay", str(tmp_path / "session"), "--port", str(free_port()))
    replay.send_signal(signal.SIGTERM)
    stderr = replay.communicate(timeout=30)[1]
    assert replay.returncode == 0 and "Traceback" not in stderr, stderr


def look_down_guard():
    from robot.geometry import CameraIntrinsics, TableGeometry, look_down_pose
    from robot.protocols import Frame
    from robot.workspace import PandaReach, PushGuard, Workspace

    table = TableGeometry()
    frame = Frame(
        np.zeros((480, 640, 3), np.uint8),
        CameraIntrinsics.from_fovy(640, 480, 55.0),
        look_down_pose((0.5, 0.0, 0.75)),
        0.0,
    )
    return frame, table, PushGuard(Workspace(), table, PandaReach(), 0.05)


def pixel_of(frame, table, x, y):
    from robot.geometry import project_points

    (uv,) = project_points(frame.intrinsics, frame.base_T_cam, np.array([[x, y, table.cloth_top_z]]))
    return float(uv[0]), float(uv[1])


def test_the_reach_map_allows_the_middle_and_not_beyond_the_workspace_box():
    from app.reach import reach_mask, reach_outline

    frame, table, guard = look_down_guard()
    mask = reach_mask(frame, table, guard.check)
    inside, near_base = pixel_of(frame, table, 0.5, 0.0), pixel_of(frame, table, 0.2, 0.0)
    assert mask[int(inside[1]), int(inside[0])]
    assert not mask[int(near_base[1]), int(near_base[0])]  # x 0.2 m: in front of the box's 0.25 m wall
    assert 0.1 < mask.mean() < 0.9 and len(reach_outline(mask)) >= 1


def test_a_refused_plan_says_in_image_terms_which_end_is_out_of_reach():
    from app.actions import PixelAction
    from app.reach import OUT_OF_REACH_END, OUT_OF_REACH_START, check_plan

    frame, table, guard = look_down_guard()
    middle = pixel_of(frame, table, 0.5, 0.0)
    outward = PixelAction(middle, pixel_of(frame, table, 0.5, 0.34), "human")
    assert check_plan(outward, frame, table, guard.check, 0.5).allowed  # ends just inside: runs as clicked
    too_far = PixelAction(middle, pixel_of(frame, table, 0.5, 0.9), "human")  # 0.9 m: never in reach
    refused = check_plan(too_far, frame, table, guard.check, 0.5)
    assert not refused.allowed and refused.reason == OUT_OF_REACH_END
    outside = PixelAction(pixel_of(frame, table, 0.2, 0.0), middle, "human")
    assert check_plan(outside, frame, table, guard.check, 0.5).reason == OUT_OF_REACH_START
    longer = PixelAction(middle, pixel_of(frame, table, 0.5, 0.5), "human")  # 0.35 of 0.5 m allowed
    shortened = check_plan(longer, frame, table, guard.check, 0.5)
    assert shortened.allowed and shortened.shortened
    assert middle[1] > shortened.end[1] > longer.end[1] or middle[1] < shortened.end[1] < longer.end[1]


def test_a_refused_plan_is_drawn_red_and_its_reason_replaces_the_execute_hint():
    from app.actions import PixelAction
    from app.console.picture import draw_plan
    from app.reach import OUT_OF_REACH_END, PlanCheck
    from perception.overlay import HUMAN_ORANGE, REFUSED_RED

    plan = PixelAction((100.0, 100.0), (300.0, 100.0), "human")
    refused, planned = np.zeros((240, 400, 3), np.uint8), np.zeros((240, 400, 3), np.uint8)
    draw_plan(refused, plan, PlanCheck(False, OUT_OF_REACH_END, label="end out of reach"))
    draw_plan(planned, plan, None)
    has = lambda image, colour: bool(np.all(image == colour, axis=2).any())  # noqa: E731
    assert has(refused, REFUSED_RED) and not has(refused, HUMAN_ORANGE)
    assert has(planned, HUMAN_ORANGE) and not has(planned, REFUSED_RED)
    text = strip(facts(stage="refused", refusal=OUT_OF_REACH_END))
    assert OUT_OF_REACH_END in text and "Execute" not in text.split("  \n")[-1]


def test_the_plot_fits_its_data_and_colours_each_actor_as_the_image_does():
    from app.console import plots
    from perception.overlay import HUMAN_ORANGE, MWORD_RED

    def rgb(bgr):
        return "#{:02x}{:02x}{:02x}".format(*bgr[::-1])

    curves = plots.trial_curves("mword", (0.82, 0.9, 0.97), [("human", (0.84, 0.88))])
    shown = plots.content(curves, 8, target=0.99)
    low, high = shown.scales["y"]["range"]
    assert 0.7 < low < 0.82 and 0.99 < high < 1.03  # the data fills the plot, the target inside it
    strokes = {s["label"]: s.get("stroke") for s in shown.series}
    assert strokes["this trial — mword"] == rgb(MWORD_RED) and strokes["pair arm 1 — human"] == rgb(
        HUMAN_ORANGE
    )
    target = shown.series[-1]
    assert target["stroke"] not in (rgb(MWORD_RED), rgb(HUMAN_ORANGE)) and "dash" in target
    assert len(shown.data) == len(shown.series) == 5 and len(shown.data[0]) == 9  # steps 0..8
    alone = plots.content(plots.trial_curves("human", (0.8,), []), 8, target=0.99)
    assert len(alone.series) == 5 and all(np.isnan(alone.data[k]).all() for k in (2, 3))  # no old pair
    heights = plots.content(plots.trial_curves("human", (4.0, None, 2.5), []), 2)
    assert np.isnan(heights.data[1][1]) and heights.scales["y"]["range"][0] >= 0.0


def test_the_heatmap_shows_on_a_blue_cloth_and_carries_its_scale_on_the_image():
    import cv2

    from perception.mword import MwordConfig, analyze
    from perception.overlay import OverlayLayers, draw_overlay

    image = cv2.imread("tests/fixtures/v1-mword-easy-seed0/frames/0000.jpg")  # the sim's blue cloth
    result = analyze(image, MwordConfig())
    heat_only = OverlayLayers(arrows=False, com=False, center_block=False, action=False)
    drawn = draw_overlay(image, result, heat_only)
    change = np.abs(drawn.astype(int) - image.astype(int)).max(axis=2)
    assert np.median(change[result.mask]) >= 15  # was ~9/255 with the tint alone
    corner = drawn[-120:, :420]  # the scale bar, bottom left: its yellow end is on the image
    assert np.any((corner[..., 2] > 200) & (corner[..., 1] > 200) & (corner[..., 0] < 80))
    off = draw_overlay(
        image, result, OverlayLayers(heatmap=False, arrows=False, com=False, center_block=False)
    )
    assert np.array_equal(off[-120:, :420], image[-120:, :420])  # no scale bar without the heatmap
