"""One bench per --out: a lock file the running bench holds, so a second bench into the same folder
is refused instead of deleting the first one's running trials as torn.

The lock is the kernel's (`flock` on `<out>/.bench.lock`): it goes with the process, so a bench that
died (even by SIGKILL) leaves no live lock and the next one takes it over without asking. The file
also says who holds it (pid, host, since when) for the refusal's one line.
"""

from __future__ import annotations

import fcntl
import os
import socket
from datetime import UTC, datetime
from pathlib import Path
from types import TracebackType

from perception.errors import ConfigError

LOCK = ".bench.lock"


def holder_line() -> str:
    return f"pid {os.getpid()} on {socket.gethostname()} since {datetime.now(UTC):%Y-%m-%d %H:%M:%S} UTC"


class OutLock:
    """Held from before the bench looks at --out (resume clears torn trials) until its reports are written."""

    def __init__(self, out: Path) -> None:
        self.path = Path(out) / LOCK
        self._handle = open(self.path, "a+", encoding="utf-8")  # noqa: SIM115 — held open while locked
        try:
            fcntl.flock(self._handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._handle.seek(0)
            holder = self._handle.read().strip() or "another bench (it has not written its pid yet)"
            self._handle.close()
            raise ConfigError(
                f"--out {out} is in use by the bench running as {holder}; wait for it to end or use "
                "another --out"
            ) from None
        self._handle.seek(0)
        self._handle.truncate()
        self._handle.write(holder_line() + "\n")
        self._handle.flush()

    def release(self) -> None:
        if not self._handle.closed:
            self._handle.truncate(0)  # before unlocking: the next holder writes its own line
            self._handle.close()

    def __enter__(self) -> OutLock:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None
    ) -> None:
        self.release()
