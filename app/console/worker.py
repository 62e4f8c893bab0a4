"""The one worker thread robot actions run on, behind the engine's busy gate.

`submit` claims the gate in the caller's thread (the callback where the request arrived), so a
second request is refused at once instead of queued, and hands the work its `Ticket`; `drop`
cancels work that has not started (losing control drops it). Expected errors go to the client that
asked; anything else is logged.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

from perception.errors import USER_ERRORS

from ..engine import BusyGate, Ticket
from .control import Notify

log = logging.getLogger("mword.console")


class Worker:
    def __init__(self, gate: BusyGate, notify: Notify, after: Callable[[], None]) -> None:
        self.gate = gate
        self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="console-action")
        self._notify, self._after = notify, after
        self._queued: tuple[Future, Ticket] | None = None
        self._lock = threading.Lock()

    def submit(self, what: str, work: Callable[[Ticket], None], client: Any) -> None:
        ticket = self.gate.claim(what)  # raises EngineBusy: nothing is queued behind a running action

        def run() -> None:
            try:
                work(ticket)
            except USER_ERRORS as error:
                self._notify(client, "Not done", str(error), "red")
            except Exception as error:
                log.exception("console action failed")
                self._notify(client, "Unexpected error", f"{type(error).__name__}: {error}", "red")
            finally:
                self.gate.release(ticket)
                self._after()

        with self._lock:
            self._queued = (self._executor.submit(run), ticket)

    def drop(self) -> bool:
        """Cancel the queued action if it has not started; True if one was dropped."""
        with self._lock:
            queued = self._queued
        if queued is not None and queued[0].cancel():
            self.gate.release(queued[1])
            return True
        return False

    def shutdown(self) -> None:
        self.drop()
        self._executor.shutdown(wait=True, cancel_futures=True)
