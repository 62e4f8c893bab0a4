"""Where bench trials run: spawned worker processes, or Ray tasks on a local instance or a cluster.

Both run the same function (`bench_trial`, around `app.evaluation.trials.run_trial`) and yield each trial's
result as it finishes, or the one-line reason it failed, so one failure never stops the others.
On Ctrl-C both drop the queue and stop the running trials, which stay torn for the next run;
local workers also die with their driver however it ends (a SIGKILL included).
"""

from __future__ import annotations

import ctypes
import dataclasses
import os
import signal
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import active_children, get_context
from pathlib import Path
from typing import Any, TypeVar

from perception.errors import MwordError

from ..session import HEADER
from .results import TrialResult, read_result
from .trials import TrialSpec, run_trial


def bench_trial(spec: TrialSpec) -> TrialResult:
    """One bench trial in this process: run it, then read its result back from the session."""
    assert spec.out is not None
    run_trial(spec)
    return read_result(spec.out, "bench", spec.max_steps)


def packed_trial(spec: TrialSpec) -> tuple[TrialResult, dict[str, bytes]]:
    """A bench trial run on a Ray node: written to a local temporary folder and sent back whole,
    so the driver writes the same session files without a shared file system."""
    assert spec.out is not None
    with tempfile.TemporaryDirectory(prefix="mword-bench-") as scratch:
        folder = Path(scratch) / spec.out.name  # same name: the session id is the folder's name
        result = bench_trial(dataclasses.replace(spec, out=folder))
        files = {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}
    return result, files


def unpack_session(spec: TrialSpec, result: TrialResult, files: dict[str, bytes]) -> TrialResult:
    """Write a packed session under its bench folder, session.json last (it marks the session whole)."""
    assert spec.out is not None
    for name in sorted(files, key=lambda n: n == HEADER):
        path = spec.out / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(files[name])
    return dataclasses.replace(result, session=str(spec.out))


Outcome = TrialResult | str  # the result, or the one-line reason the trial failed
T = TypeVar("T")


def _describe(error: BaseException) -> str:
    if isinstance(error, MwordError):
        return str(error)
    where = traceback.extract_tb(error.__traceback__)[-1] if error.__traceback__ else None
    at = f" (at {Path(where.filename).name}:{where.lineno})" if where else ""
    return f"{type(error).__name__}: {error}{at}"


def guarded(trial: Callable[[TrialSpec], T], spec: TrialSpec) -> tuple[TrialSpec, T | str]:
    """Run a trial; a failure becomes its message so the bench records it and goes on."""
    try:
        return spec, trial(spec)
    except Exception as error:  # noqa: BLE001 — any trial failure, bug or not, is recorded, not fatal
        return spec, _describe(error)


PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _worker_start(driver: int) -> None:
    """Workers leave Ctrl-C to the driver, which cancels the queue and stops them in one place; and
    they die with the driver, however it ends (SIGKILL included): a reparented worker would go on
    running queued trials into an --out that another bench may hold by now.

    On Linux the kernel kills the worker when the process that spawned it exits (prctl
    PR_SET_PDEATHSIG; the pool spawns its workers from the driver's main thread, whose end is the
    driver's end). Elsewhere a thread watches for the worker being reparented."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform == "linux":
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")
    else:
        threading.Thread(target=_watch_driver, args=(driver,), name="watch-driver", daemon=True).start()
    if os.getppid() != driver:  # the driver died before the death signal was armed
        os._exit(1)


def _watch_driver(driver: int) -> None:
    while os.getppid() == driver:
        time.sleep(0.2)
    os._exit(1)


class LocalRunner:
    """Trials in spawned worker processes (spawn: MuJoCo and the GL context do not survive fork)."""

    def __init__(self, workers: int, trial: Callable[[TrialSpec], TrialResult] = bench_trial) -> None:
        self.workers, self.trial = workers, trial

    def run(self, specs: Sequence[TrialSpec]) -> Iterator[tuple[TrialSpec, Outcome]]:
        pool = ProcessPoolExecutor(
            min(self.workers, len(specs)), get_context("spawn"), _worker_start, (os.getpid(),)
        )
        futures = {pool.submit(guarded, self.trial, spec): spec for spec in specs}
        try:
            for future in as_completed(futures):
                try:
                    yield future.result()
                except BrokenProcessPool as error:  # a worker died (a crash in native code)
                    yield futures[future], f"the worker process died ({error})"
        except BaseException:
            # Ctrl-C (or the caller stopped): drop the queue and stop the running trials, which are left
            # torn for a rerun; the worker processes are this process's only multiprocessing children.
            pool.shutdown(wait=False, cancel_futures=True)
            for child in active_children():
                child.terminate()
            raise
        finally:
            pool.shutdown(wait=True)


class RayRunner:
    """The same trials as Ray tasks: a local Ray instance on `workers` CPUs, or the cluster at `address`."""

    def __init__(self, address: str | None, workers: int) -> None:
        self.address, self.workers = address, workers

    def run(self, specs: Sequence[TrialSpec]) -> Iterator[tuple[TrialSpec, Outcome]]:
        import logging

        import ray

        if self.address is None:
            ray.init(
                num_cpus=self.workers,
                include_dashboard=False,
                logging_level=logging.WARNING,
                log_to_driver=False,
            )
        else:
            ray.init(address=self.address, logging_level=logging.WARNING, log_to_driver=False)
        remote: Any = ray.remote(num_cpus=1, max_retries=0)(guarded)
        submitted = {remote.remote(packed_trial, spec): spec for spec in specs}
        pending = list(submitted)
        try:
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                try:
                    spec, packed = ray.get(ready[0])
                except ray.exceptions.RayError as error:  # the task's worker or node died
                    yield submitted[ready[0]], f"the Ray task died ({type(error).__name__}: {error})"
                    continue
                yield spec, packed if isinstance(packed, str) else unpack_session(spec, *packed)
        finally:
            for ref in pending:  # Ctrl-C: cancel what has not finished
                ray.cancel(ref, force=True)
            ray.shutdown()


Runner = LocalRunner | RayRunner
