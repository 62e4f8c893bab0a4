"""The live picture's path to the pages: encoded once for every page that shows it, and queued on
viser's event-loop thread (app/console/frames.py says why: a frame queued from the frame thread
raced viser's asyncio.Event and raised "deque mutated during iteration")."""

import threading

import numpy as np
from viser.infra._async_message_buffer import AsyncMessageBuffer

import app.console.pages
from tests.browser import RawClient, sim_console
from tests.headless import wait_for


def test_a_frame_is_encoded_once_for_all_pages_and_queued_on_the_viser_loop(tmp_path, monkeypatch):
    with sim_console(tmp_path, "human", 5) as console:
        clients = [RawClient(console.server.get_port()) for _ in range(2)]
        wait_for(lambda: len(console.pages.pages) == 2, what="two pages")
        loop_thread: list[int] = []
        loop = console.server.get_event_loop()
        loop.call_soon_threadsafe(lambda: loop_thread.append(threading.get_ident()))
        wait_for(lambda: loop_thread, what="the loop's thread")

        queued: list[int] = []
        push = AsyncMessageBuffer.push

        def spy_push(buffer, message):
            if "_data" in getattr(message, "updates", {}):
                queued.append(threading.get_ident())
            return push(buffer, message)

        encodes: list[int] = []
        encode = app.console.pages.encode_jpeg

        def counting_encode(image):
            encodes.append(1)
            return encode(image)

        monkeypatch.setattr(AsyncMessageBuffer, "push", spy_push)
        monkeypatch.setattr(app.console.pages, "encode_jpeg", counting_encode)
        console._running = False  # the console's own frame loop stops: this thread sends the frame
        console._frame_thread.join(timeout=10)
        frame = np.full((console.layout.height, console.layout.width, 3), 120, np.uint8)
        assert console.pages.send_frame(frame) == 2
        assert len(encodes) == 1  # one JPEG for both pages (same layers, same marks)
        wait_for(lambda: len(queued) >= 2, what="the frame's messages")
        assert set(queued) == set(loop_thread)  # never from the sending thread
        for client in clients:
            client.close()
