"""The console against raw websocket clients and plain HTTP: who may connect, one action at a
time, the heartbeat, bad messages. No browser: these are what a hostile or broken client sends."""

import http.client
import logging
import socket
import time

import pytest
import websockets

from app.console.gate import HEARTBEAT_S, start_server
from perception.errors import ConfigError
from tests.headless import wait_for

from .browser import CAMERA_MESSAGE, RawClient, sim_console


@pytest.fixture(scope="module")
def console(tmp_path_factory):
    with sim_console(tmp_path_factory.mktemp("sessions"), actor="mword", max_steps=20) as console:
        yield console


def connect(console, **kwargs):
    before = set(console.pages.pages)
    client = RawClient(console.server.get_port(), **kwargs)
    new = wait_for(lambda: sorted(set(console.pages.pages) - before), what="the raw client's page")
    return client, console.pages.pages[new[0]]


def take_control(console, client, page):
    client.press(page.panel.take)
    wait_for(lambda: console.control.holds(page.client.client_id), what="control taken")


def test_two_execute_messages_back_to_back_give_one_push(console, monkeypatch):
    notices = []
    notify = console.notify
    monkeypatch.setattr(
        console,
        "notify",
        lambda client, title, body, colour="blue": (
            notices.append(body),
            notify(client, title, body, colour),
        ),
    )
    client, page = connect(console)
    take_control(console, client, page)
    client.press(page.panel.start)
    wait_for(
        lambda: (
            console.engine.trial is not None
            and not console.engine.busy
            and console.state.proposal is not None
        ),
        timeout=60,
        what="a trial with a proposal",
    )
    steps = console.engine.trial.steps
    client.press(page.panel.execute)
    client.press(page.panel.execute)
    # The second Execute is handled: refused as busy (a second push would never send this).
    wait_for(lambda: any("busy (pushing)" in notice for notice in notices), what="the second Execute refused")
    wait_for(
        lambda: console.engine.trial.steps > steps and not console.engine.busy,
        timeout=30,
        what="the push",
    )
    assert console.engine.trial.steps == steps + 1
    console.control.lose(page.client.client_id, "test over")
    client.close()


def test_a_non_finite_click_is_logged_and_the_sender_told(console, caplog):
    """viser casts the ray to floats ("nan" passes; a message it cannot decode closes that
    client's connection, the server goes on); the console refuses what is not a finite ray."""
    client, page = connect(console)
    take_control(console, client, page)
    with caplog.at_level(logging.WARNING, logger="mword.console"):
        client.send(
            {
                "type": "SceneNodeClickMessage",
                "name": "/image_0",
                "instance_index": None,
                "ray_origin": ["nan", "0", "1"],
                "ray_direction": [0.0, 0.0, -1.0],
                "screen_pos": [0.5, 0.5],
                "modifier": None,
                "owner": str(page.client.client_id),
            }
        )
        wait_for(lambda: "Bad input" in console.messages.get(page.client.client_id, ""), what="the notice")
    assert any("bad message" in r.getMessage() for r in caplog.records)
    client.set_value(page.panel.inputs["seed"], -5)  # min is not enforced by viser
    wait_for(lambda: "seed must be" in console.messages.get(page.client.client_id, ""), what="the refusal")
    client.set_value(page.panel.inputs["task"], 5)  # viser casts it to "5"
    wait_for(lambda: "task must be" in console.messages.get(page.client.client_id, ""), what="the refusal")
    assert console.state.settings.seed == 0 and console.state.settings.task == "easy"
    assert page.panel.inputs["seed"].value == 0 and page.panel.inputs["task"].value == "easy"  # reverted
    console.control.lose(page.client.client_id, "test over")
    client.close()


def test_an_observers_settings_edit_is_refused_and_reverted(console, monkeypatch):
    refusals = []
    notify = console.notify
    monkeypatch.setattr(
        console,
        "notify",
        lambda client, title, body, *args, **kwargs: (
            refusals.append(client.client_id) if "observing" in body else None,
            notify(client, title, body, *args, **kwargs),
        ),
    )
    holder, holder_page = connect(console)
    take_control(console, holder, holder_page)
    observer, page = connect(console)
    observer.set_value(page.panel.inputs["stretch_cm"], 20.0)
    observer.set_value(page.panel.inputs["task"], "hard")
    wait_for(  # both edits handled (and refused): an accepted one would not be counted
        lambda: refusals.count(page.client.client_id) == 2, what="both edits refused"
    )
    assert console.state.settings.stretch_cm == 9.0 and console.state.settings.task == "easy"
    assert page.panel.inputs["stretch_cm"].value == 9.0 and page.panel.inputs["task"].value == "easy"
    assert "observing" not in console.messages.get(
        holder_page.client.client_id, ""
    )  # not the holder's message
    console.control.lose(holder_page.client.client_id, "test over")
    holder.close()
    observer.close()


def test_websockets_from_another_origin_are_refused(console):
    with pytest.raises(websockets.exceptions.InvalidStatus) as refused:
        RawClient(console.server.get_port(), origin="http://evil.example")
    assert refused.value.response.status_code == 403
    connection = http.client.HTTPConnection("127.0.0.1", console.server.get_port(), timeout=5)
    connection.request("GET", "/", headers={"Host": "evil.example:80"})  # DNS rebinding
    assert connection.getresponse().status == 403


def test_the_page_cannot_be_framed(console):
    connection = http.client.HTTPConnection("127.0.0.1", console.server.get_port(), timeout=5)
    connection.request("GET", "/")
    response = connection.getresponse()
    assert response.status == 200
    assert response.getheader("X-Frame-Options") == "DENY"
    assert "frame-ancestors 'none'" in response.getheader("Content-Security-Policy")


def test_a_token_guards_page_and_websocket():
    server = start_server("127.0.0.1", 0, token="s3cret")
    try:
        port = server.get_port()
        connection = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
        connection.request("GET", "/")
        assert connection.getresponse().status == 403
        connection = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
        connection.request("GET", "/s3cret/")
        assert connection.getresponse().status == 200
        with pytest.raises(websockets.exceptions.InvalidStatus):
            RawClient(port)
        RawClient(port, path="/s3cret").close()
    finally:
        server.stop()


def test_a_busy_port_is_an_error_naming_it():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(ConfigError, match=f"port {port} .*in use"):
            start_server("127.0.0.1", port)


def test_a_controller_that_stops_answering_loses_control(console):
    """A raw TCP client completes the handshake, takes control, then never reads again: its
    pongs stop, and the heartbeat ends its control within ping interval + timeout."""
    import base64
    import os

    import msgspec
    import viser

    port = console.server.get_port()
    before = set(console.pages.pages)
    raw = socket.create_connection(("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    raw.sendall(
        (
            f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\nOrigin: http://127.0.0.1:{port}\r\n"
            f"Sec-WebSocket-Protocol: viser-v{viser.__version__}\r\n\r\n"
        ).encode()
    )
    assert b" 101 " in raw.recv(4096).split(b"\r\n", 1)[0]

    def send(message):
        payload, mask = msgspec.msgpack.encode(message), os.urandom(4)
        header = (
            bytes([0x82, 0x80 | 126]) + len(payload).to_bytes(2, "big")
            if len(payload) > 125
            else bytes([0x82, 0x80 | len(payload)])
        )
        raw.sendall(header + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))

    send(CAMERA_MESSAGE)
    page = console.pages.pages[wait_for(lambda: sorted(set(console.pages.pages) - before), what="page")[0]]
    send({"type": "GuiUpdateMessage", "uuid": page.panel.take._impl.uuid, "updates": {"value": True}})
    wait_for(lambda: console.control.holds(page.client.client_id), what="control taken")
    frozen = time.monotonic()
    wait_for(lambda: console.control.holder is None, timeout=15, what="control lost")
    assert time.monotonic() - frozen <= sum(HEARTBEAT_S) + 2.0
    raw.close()


def test_a_number_setting_of_the_wrong_type_is_refused_before_viser_casts_it(console):
    """viser would cast `true`, 1.9 and "1" to the Seed's int 1 before any callback saw them."""
    client, page = connect(console)
    take_control(console, client, page)
    cid = page.client.client_id
    for name, value, refusal in [
        ("seed", True, "seed must be a whole number, not True"),
        ("seed", 1.9, "seed must be a whole number, not 1.9"),
        ("seed", "1", "seed must be a whole number, not '1'"),
        ("max_steps", True, "max_steps must be a whole number, not True"),
        ("stretch_cm", "12", "stretch_cm must be a number, not '12'"),
    ]:
        console.messages[cid] = ""
        client.set_value(page.panel.inputs[name], value)
        wait_for(lambda refusal=refusal: refusal in console.messages.get(cid, ""), what=refusal)
    assert (console.state.settings.seed, console.state.settings.max_steps) == (0, 20)
    assert console.state.settings.stretch_cm == 9.0
    assert page.panel.inputs["seed"].value == 0 and page.panel.inputs["max_steps"].value == 20
    client.set_value(page.panel.inputs["seed"], 3)  # a whole number still goes through
    wait_for(lambda: console.state.settings.seed == 3, what="the seed edit")
    client.set_value(page.panel.inputs["seed"], 0)
    wait_for(lambda: console.state.settings.seed == 0, what="the seed back")
    console.control.lose(cid, "test over")
    client.close()
