"""The control lock, and the guard every console callback goes through.

One client controls; the others observe. Losing control (release, disconnect — the websocket
heartbeat included —, an e-stop, a fault) runs the `on_stop` hooks at once, which end Auto-run
and drop whatever was queued. Whether the robot is busy is the engine's gate alone
(`app.engine.BusyGate`, claimed by `Worker.submit` in the callback where a request arrives).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Any, Literal

import viser
from viser._messages import GuiUpdateMessage

from perception.errors import USER_ERRORS

from ..actions import ActionError

log = logging.getLogger("mword.console")


class BadMessage(ActionError):
    """A message from a client that no page of ours sends (wrong type, out of range, ...)."""


class ControlLock:
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._holder: int | None = None
        self.on_stop: list[Callable[[str], None]] = []  # end Auto-run, drop queued work (why)

    @property
    def holder(self) -> int | None:
        return self._holder

    def holds(self, client_id: int | None) -> bool:
        return client_id is not None and self._holder == client_id

    def take(self, client_id: int) -> None:
        with self._lock:
            if self._holder is not None and self._holder != client_id:
                raise ActionError(f"client {self._holder} has control; ask them to release it")
            self._holder = client_id

    def lose(self, client_id: int | None, why: str) -> None:
        """`client_id` loses control (None: whoever holds it), e.g. on disconnect or e-stop."""
        with self._lock:
            holder = self._holder
            if holder is None or (client_id is not None and holder != client_id):
                return
            self._holder = None
        self.interrupt(f"client {holder} lost control: {why}")

    def interrupt(self, why: str) -> None:
        """End Auto-run and drop queued work, keeping control where it is (e-stop, fault)."""
        for hook in self.on_stop:
            hook(why)


Colour = Literal["blue", "red", "green", "yellow"]  # a notification's, by what it says
Notify = Callable[[Any, str, str, Colour], None]  # (client, title, body, colour)


def guarded(
    handler: Callable[[Any], None],
    control: ControlLock,
    notify: Notify,
    after: Callable[[], None],
    needs_control: bool = True,
    revert: Callable[[Any], None] | None = None,
) -> Callable[[Any], None]:
    """A GUI callback: control check, then the handler; a refused or bad input is reverted on the
    client's handle, an expected error becomes a notification to the client that caused it, a
    bad message is also logged, and anything else is logged with its traceback — the server lives."""

    def callback(event: Any) -> None:
        if event.client_id is None:
            return  # viser calls update callbacks for the server's own assignments (a revert): not a request
        try:
            if needs_control and not control.holds(event.client_id):
                raise ActionError("you are observing: press 'Take control' to act")
            handler(event)
        except BadMessage as error:
            log.warning("bad message from client %s: %s", event.client_id, error)
            if revert is not None:
                revert(event)
            notify(event.client, "Bad input", str(error), "red")
        except USER_ERRORS as error:
            if revert is not None:
                revert(event)
            notify(event.client, "Not done", str(error), "red")
        except Exception as error:
            log.exception("console callback failed")
            notify(event.client, "Unexpected error", f"{type(error).__name__}: {error}", "red")
        after()

    return callback


def check_before_cast(
    client: viser.ClientHandle,
    inputs: dict[str, Any],
    check: Callable[[str, Any], None],
    refused: Callable[[str, BadMessage], None],
) -> None:
    """Check what a page sent for these inputs before viser casts it.

    viser 1.1.1 casts a GuiUpdateMessage's value to the input's Python type before any callback
    runs (`int(True)`, `int(1.9)` and `int("1")` are all 1) and applies it, so a callback cannot
    tell a 1 from a `true`. This handler goes first in the client connection's handler list (viser
    calls them in order, with the one message): a value `check` refuses is taken out of the message,
    so viser applies and broadcasts nothing, the page is sent the kept value back and `refused` is
    told. It reaches into viser's connection (`_incoming_handlers`), so it is tied to viser 1.1.1.
    """
    names = {handle._impl.uuid: name for name, handle in inputs.items()}

    def before_viser(client_id: int, message: GuiUpdateMessage) -> None:
        name = names.get(message.uuid)
        if name is None or "value" not in message.updates:
            return
        try:
            check(name, message.updates["value"])
        except BadMessage as error:
            del message.updates["value"]
            connection = client._websock_connection
            connection.queue_message(GuiUpdateMessage(message.uuid, {"value": inputs[name].value}))
            refused(name, error)

    handlers = client._websock_connection._incoming_handlers
    handlers.setdefault(GuiUpdateMessage, []).insert(0, before_viser)  # type: ignore[arg-type]
