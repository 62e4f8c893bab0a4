"""The one worker thread robot actions run on, behind the action slot.

`submit` claims the slot in the caller's thread (the callback where the request arrived), so a
second request is refused at once instead of queued; `drop` cancels work that has not started
(losing control drops it). Expected errors go to the client that asked; anything else is logged.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

from perception.errors import USER_ERRORS

from .control import ActionSlot, Notify

log = logging.getLogger("mword.console")


class Worker:
    def __init__(self, notify: Notify, after: Callable[[], None]) -> None:
        self.slot = ActionSlot()
        self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="console-action")
        self._notify, self._after = notify, after
        self._queued: Future | None = None
        self._lock = threading.Lock()

    def submit(self, what: str, work: Callable[[], None], client: Any) -> None:
        self.slot.claim(what)  # raises EngineBusy: nothing is queued behind a running action

        def run() -> None:
            try:
                work()
            except USER_ERRORS as error:
                self._notify(client, "Not done", str(error), "red")
            except Exception as error:
                log.exception("console action failed")
                self._notify(client, "Unexpected error", f"{type(error).__name__}: {error}", "red")
            finally:
                self.slot.release()
                self._after()

        with self._lock:
            self._queued = self._executor.submit(run)

    def drop(self) -> bool:
        """Cancel the queued action if it has not started; True if one was dropped."""
        with self._lock:
            queued = self._queued
        if queued is not None and queued.cancel():
            self.slot.release()
            return True
        return False

    def shutdown(self) -> None:
        self.drop()
        self._executor.shutdown(wait=True, cancel_futures=True)
