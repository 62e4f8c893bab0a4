"""The console's study arms against a raw websocket client (viser's own messages, no browser): a
blind human arm shows no mWORD layer and cannot be made to, records the participant, no shown
layer and think time, and ends with Done; an assisted arm records its layers; on the robot the
task, cloth and replicate are given before Start and recorded."""

import shutil

import pytest

from app.console import Console
from app.engine import TrialEngine
from app.records import StopCode
from app.session import load_session
from robot.folder_camera import FolderCamera
from robot.live import with_live_camera
from robot.rig import Rig
from tests.headless import wait_for

from .browser import RawClient, sim_console
from .test_franka import CONFIG, ROOT, connect

LAYER_NAMES = ["heatmap", "arrows", "center_block", "com", "action"]


@pytest.fixture(scope="module")
def console(tmp_path_factory):
    with sim_console(tmp_path_factory.mktemp("sessions"), actor="human", max_steps=3) as console:
        yield console


def join(console):
    before = set(console.pages.pages)
    client = RawClient(console.server.get_port())
    new = wait_for(lambda: sorted(set(console.pages.pages) - before), what="the raw client's page")
    page = console.pages.pages[new[0]]
    client.press(page.panel.take)
    wait_for(lambda: console.control.holds(page.client.client_id), what="control taken")
    return client, page


def click(client, console, page, pixel):
    """A click straight down onto image pixel (u, v), as viser sends it."""
    layout = console.layout
    x = (pixel[0] / layout.width - 0.5) * layout.render_w + layout.position(0)[0]
    y = (pixel[1] / layout.height - 0.5) * layout.render_h
    client.send(
        {
            "type": "SceneNodeClickMessage",
            "name": "/image_0",
            "instance_index": None,
            "ray_origin": [x, -y, 1.0],
            "ray_direction": [0.0, 0.0, -1.0],
            "screen_pos": [0.5, 0.5],
            "modifier": None,
            "owner": str(page.client.client_id),
        }
    )


def idle_trial(console):
    return wait_for(
        lambda: console.engine.trial is not None and not console.engine.busy and console.engine.last.result,
        timeout=120,
        what="a trial started",
    )


def test_a_blind_human_arm_shows_no_layer_records_the_participant_and_think_time_and_ends_with_done(console):
    client, page = join(console)
    client.set_value(page.panel.inputs["participant"], "A")
    holds = page.client.client_id
    wait_for(
        lambda: console.state.settings.participant == "A" or not console.control.holds(holds),
        what="the participant set",
    )
    assert console.state.settings.participant == "A", console.messages.get(holds)  # why, if refused
    boxes = page.panel.layers
    wait_for(lambda: not any(box.value for box in boxes.values()), what="the layers off")
    assert all(box.disabled for box in boxes.values())
    client.set_value(boxes["heatmap"], True)  # what a page could still send
    wait_for(lambda: "blind arm" in console.messages.get(page.client.client_id, ""), what="the refusal")
    assert not boxes["heatmap"].value and console.snapshot().blind
    assert "You are participant A" in page.panel.status.content

    client.press(page.panel.start)
    idle_trial(console)
    result = console.engine.last.result
    click(client, console, page, result.operation_point)
    wait_for(lambda: console.state.pending is not None, what="the first click")
    click(client, console, page, result.stretch_end)
    wait_for(lambda: console.state.planned is not None, what="the plan")
    client.press(page.panel.execute)
    wait_for(lambda: console.engine.trial.steps == 1 and not console.engine.busy, timeout=60, what="the push")
    client.press(page.panel.done)
    wait_for(lambda: console.engine.trial.stop is not None and not console.engine.busy, what="Done")

    session = load_session(console.engine.trial.folder)
    header = session.header
    assert (header.participant, header.condition, header.shown_layers) == ("A", "human", [])
    assert (
        header.outcome.stop.code is StopCode.OPERATOR
        and "participant A pressed Done" in header.outcome.stop.detail
    )
    assert session.steps[0].think_s is None and session.steps[1].think_s > 0
    assert not any(box.value for box in boxes.values())  # still blind once it stopped
    client.close()


def test_an_assisted_human_arm_shows_and_records_mwords_layers(console):
    client, page = join(console)
    client.set_value(page.panel.inputs["assisted"], True)
    wait_for(lambda: console.state.settings.assisted, what="assisted set")
    client.press(page.panel.start)
    wait_for(
        lambda: (
            console.engine.trial is not None and console.engine.trial.labels.condition == "human-assisted"
        ),
        timeout=120,
        what="the assisted trial",
    )
    wait_for(lambda: all(box.value for box in page.panel.layers.values()), what="the layers given back")
    assert not any(box.disabled for box in page.panel.layers.values())
    header = load_session(console.engine.trial.folder).header
    assert header.condition == "human-assisted" and header.shown_layers == LAYER_NAMES
    wait_for(lambda: not console.engine.busy, timeout=120, what="step 0 recorded")  # Done is off until then
    client.press(page.panel.done)
    wait_for(
        lambda: console.engine.trial.stop is not None and not console.engine.busy,
        what=f"Done ({console.messages}, {console.control.holder}, {console.engine.gate.what})",
    )
    console.state.settings.assisted = False
    client.close()


def test_on_the_robot_the_controller_gives_task_cloth_and_replicate_before_start(tmp_path):
    frames = tmp_path / "camera"
    frames.mkdir()
    shutil.copy(ROOT / "static" / "sample_cloth.png", frames / "0.png")
    robot, _ = connect()
    rig, live = with_live_camera(Rig("franka", FolderCamera(frames), robot, CONFIG.table))
    engine = TrialEngine(rig, sessions_root=tmp_path / "sessions")  # flat at step 0: one image
    engine.observe()
    console = Console(engine, live, "127.0.0.1", 0, "easy", 0, actor="mword")
    try:
        client, page = join(console)
        assert page.panel.inputs["cloth"].visible and not page.panel.inputs["seed"].visible
        client.press(page.panel.capture)
        wait_for(lambda: engine.reference_coverage is not None and not engine.busy, what="the flat reference")
        client.press(page.panel.start)
        wait_for(
            lambda: "cloth's label" in console.messages.get(page.client.client_id, ""), what="the refusal"
        )
        assert engine.trial is None
        for name, value in (("task", "hard"), ("cloth", "towel-2"), ("replicate", 3)):
            client.set_value(page.panel.inputs[name], value)
            wait_for(
                lambda name=name, value=value: getattr(console.state.settings, name) == value,
                what=f"{name} set ({console.messages})",
            )
        client.press(page.panel.start)
        wait_for(lambda: engine.trial is not None and not engine.busy, what="the trial")
        header = load_session(engine.trial.folder).header
        assert (header.task, header.seed, header.cloth, header.replicate) == ("hard", None, "towel-2", 3)
        assert header.condition == "mword" and header.shown_layers == LAYER_NAMES
        client.close()
    finally:
        console.stop()
        engine.close()
        rig.close()
