"""Helpers for the console tests: a console on the simulated world, and a raw websocket client
speaking viser's protocol for the gate and message tests."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from app.console import Console
from app.console.study_walk import StudyWalk
from app.engine import StopRule, TrialConfig, TrialEngine
from app.profiles import PROFILES
from robot.live import with_live_camera
from robot.sim.rig import open_sim_rig


@contextmanager
def sim_console(
    sessions: Path,
    actor: str,
    max_steps: int,
    study: StudyWalk | None = None,
    profiles: Path = PROFILES,
) -> Iterator[Console]:
    """A console on the simulated world, on a free port, with easy seed 0 loaded (the state most
    tests build, so it is cached once per run); `study`: the plan it walks; `profiles`: the folder
    its tuning panel saves to and loads from."""
    rig, live = with_live_camera(open_sim_rig())
    engine = TrialEngine(rig, TrialConfig(stop=StopRule(max_steps=max_steps)), sessions)
    assert rig.tasks is not None
    rig.tasks.load("easy", 0)
    engine.observe()
    console = Console(engine, live, "127.0.0.1", 0, "easy", 0, actor=actor, study=study, profiles=profiles)
    try:
        yield console
    finally:
        console.stop()
        engine.close()
        rig.close()


CAMERA_MESSAGE = {
    "type": "ViewerCameraMessage",
    "wxyz": [0.0, 1.0, 0.0, 0.0],
    "position": [0.0, 0.0, 1.0],
    "fov": 1.3,
    "near": 0.01,
    "far": 100.0,
    "image_height": 800,
    "image_width": 800,
    "look_at": [0.0, 0.0, 0.0],
    "up_direction": [0.0, 1.0, 0.0],
}


class RawClient:
    """A websocket client speaking viser's protocol by hand (msgpack messages), as a hostile or
    scripted client would: it sends what no page of ours sends."""

    def __init__(self, port: int, origin: str | None = None, path: str = "/") -> None:
        import viser
        from websockets.sync.client import connect

        self.socket = connect(
            f"ws://127.0.0.1:{port}{path}",
            origin=origin or f"http://127.0.0.1:{port}",
            subprotocols=[f"viser-v{viser.__version__}"],
            max_queue=None,
            open_timeout=10,
        )
        self.send(CAMERA_MESSAGE)  # viser runs its connect callbacks on a client's first camera state

    def send(self, message: dict) -> None:
        import msgspec

        self.socket.send(msgspec.msgpack.encode(message))

    def press(self, handle) -> None:
        self.press_uuid(handle._impl.uuid)

    def press_uuid(self, uuid: str) -> None:
        self.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": True}})

    def messages(self, timeout: float = 60) -> Iterator[dict]:
        """The server's messages as they arrive (TimeoutError after `timeout` s of silence). viser's
        wire frame: [8 bytes] msgpack size, [8 bytes] compressed size, zstd-compressed msgpack
        {"messages": [...]}, then binary buffers."""
        import msgspec
        import zstandard

        while True:
            frame = self.socket.recv(timeout=timeout)
            compressed = int.from_bytes(frame[8:16], "little")
            inner = zstandard.ZstdDecompressor().decompress(
                frame[16 : 16 + compressed], max_output_size=int.from_bytes(frame[:8], "little")
            )
            yield from msgspec.msgpack.decode(inner)["messages"]

    def buttons(self, *labels: str) -> dict[str, str]:
        """The uuids of the buttons with these labels, for a client without handles (a server in
        another process)."""
        found: dict[str, str] = {}
        for message in self.messages():
            if message["type"] == "GuiButtonMessage" and message["props"]["label"] in labels:
                found[message["props"]["label"]] = message["uuid"]
                if len(found) == len(labels):
                    break
        return found

    def set_value(self, handle, value) -> None:
        self.send({"type": "GuiUpdateMessage", "uuid": handle._impl.uuid, "updates": {"value": value}})

    def close(self) -> None:
        self.socket.close()
