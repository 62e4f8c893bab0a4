"""Session folders (DESIGN.md contract 4): session.json + steps.jsonl + frames/.

Every step is appended to steps.jsonl and fsync'd before the call returns, and its frame is
written first, so a crash loses at most the step in flight; a frame that cannot be written does not
lose the step (the push has happened): the step is recorded with the error instead. session.json
is rewritten atomically (temp file + rename) when its header changes, and at the end with the
trial's outcome. `StepRecord` is the one schema for a step: the engine writes it, replay and bench
read it, and readers accept sessions written before a field existed.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import secrets
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import cv2
import msgspec
import numpy as np

from perception.errors import MwordError

FORMAT_VERSION = 1
HEADER = "session.json"
STEPS = "steps.jsonl"
FRAMES = "frames"


class SessionError(MwordError, ValueError):
    """A folder that is not a readable session; the message names the file (and line)."""


@dataclass(frozen=True)
class StepRecord:
    """One line of steps.jsonl. Step 0 is the initial observation (`policy` "observation", no action).

    `policy` is who acted in this step (a trial may switch actor); `action` holds the push in pixels
    and in metres (`distance` below `requested_distance` when it was shortened); `estopped` marks a
    push the e-stop interrupted; `fault` the robot's message when motion failed.
    """

    step: int
    coverage: float
    relative_coverage: float | None
    policy: str = "observation"
    started: str = ""
    ended: str = ""
    normalized_improvement: float | None = None
    action: dict[str, Any] | None = None
    robot: dict[str, Any] | None = None
    fault: str | None = None
    problem: str | None = None
    estopped: bool = False
    mword: dict[str, Any] | None = None
    frame: str | None = None
    frame_error: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Any, where: str) -> StepRecord:
        """A stored step; keys this version does not know are ignored (a newer writer's)."""
        if not isinstance(data, dict):
            raise SessionError(f"{where}: a step must be a JSON object")
        missing = [key for key in REQUIRED_STEP if key not in data]
        if missing:
            raise SessionError(
                f"{where}: a step needs {', '.join(REQUIRED_STEP)} (missing {', '.join(missing)})"
            )
        known = {f.name for f in dataclasses.fields(cls)}
        try:
            return msgspec.convert({k: v for k, v in data.items() if k in known}, cls, strict=False)
        except msgspec.ValidationError as error:
            raise SessionError(f"{where}: {error}") from None

    @property
    def pixels(self) -> tuple[tuple[float, float], tuple[float, float]] | None:
        """The push's (start, end) in pixels, if this step acted."""
        if not self.action or not self.action.get("pixels"):
            return None
        pixels = self.action["pixels"]
        return (float(pixels["start"][0]), float(pixels["start"][1])), (
            float(pixels["end"][0]),
            float(pixels["end"][1]),
        )


def now_iso() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def new_session_id(prefix: str) -> str:
    stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    return f"{stamp}-{prefix}-{secrets.token_hex(2)}"


def _write_atomic(path: Path, text: str) -> None:
    temporary = path.with_name(f".{path.name}.tmp")
    with open(temporary, "w", encoding="utf-8") as handle:
        handle.write(text)
        handle.flush()
        os.fsync(handle.fileno())
    temporary.replace(path)


class SessionWriter:
    """Creates the folder and appends steps; `header` is the session.json content."""

    def __init__(self, folder: Path, header: dict[str, Any]) -> None:
        self.folder = Path(folder)
        if (self.folder / STEPS).exists():
            raise SessionError(f"{self.folder} already holds a session; choose another --out folder")
        (self.folder / FRAMES).mkdir(parents=True, exist_ok=True)
        self.header = {
            "format_version": FORMAT_VERSION,
            "id": self.folder.name,
            "created": now_iso(),
            **header,
        }
        _write_atomic(self.folder / HEADER, json.dumps(self.header, indent=2))
        self._steps = open(self.folder / STEPS, "a", encoding="utf-8")

    def update_header(self, **changes: Any) -> None:
        self.header.update(changes)
        _write_atomic(self.folder / HEADER, json.dumps(self.header, indent=2))

    def write_frame(self, step: int, image: np.ndarray) -> str:
        """Encode in memory and write bytes: cv2.imwrite cannot take every path (non-UTF-8 ones crash it)."""
        relative = f"{FRAMES}/{step:04d}.jpg"
        ok, encoded = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 90])
        if not ok:
            raise OSError(f"could not encode frame {step} as JPEG")
        (self.folder / relative).write_bytes(encoded.tobytes())
        return relative

    def append_step(self, record: StepRecord) -> None:
        self._steps.write(json.dumps(record.to_dict(), allow_nan=False) + "\n")
        self._steps.flush()
        os.fsync(self._steps.fileno())

    def finish(self, outcome: dict[str, Any]) -> None:
        """The header rewritten (atomically) with how the trial ended; a reader that finds no
        `outcome` knows the session was cut off."""
        self.update_header(outcome=outcome)

    def close(self) -> None:
        if not self._steps.closed:
            self._steps.close()

    def discard(self) -> None:
        """Remove a session that never recorded a step (its trial failed to start)."""
        self.close()
        for path in sorted(self.folder.rglob("*"), reverse=True):
            path.rmdir() if path.is_dir() else path.unlink()
        self.folder.rmdir()


@dataclass
class Session:
    folder: Path
    header: dict[str, Any]
    steps: list[StepRecord] = field(default_factory=list)
    truncated: bool = False  # the last line was cut off (crash mid-write) and was skipped

    def frame_path(self, step: StepRecord) -> Path | None:
        """The step's frame file, or None if it has none, it is missing, or the path points outside
        the session folder (a session file is data, never a way to open other files)."""
        if not step.frame:
            return None
        root = self.folder.resolve()
        path = (root / step.frame).resolve()
        if not path.is_relative_to(root) or not path.is_file():
            return None
        return path

    @property
    def coverages(self) -> list[float]:
        return [s.coverage for s in self.steps]

    @property
    def outcome(self) -> dict[str, Any] | None:
        """How the trial ended (None: cut off, or written before outcomes were recorded)."""
        outcome = self.header.get("outcome")
        return outcome if isinstance(outcome, dict) else None


REQUIRED_HEADER = ("format_version", "id", "policy", "reference_coverage")
REQUIRED_STEP = ("step", "coverage", "relative_coverage")


def _refuse_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number a session may hold")


def load_session(folder: str | Path) -> Session:
    """Read a session folder; a partial session opens up to its last complete step."""
    folder = Path(folder)
    header_path = folder / HEADER
    if not header_path.is_file():
        raise SessionError(f"{folder}: no {HEADER} here — not a session folder")
    try:
        header = json.loads(header_path.read_text(encoding="utf-8"), parse_constant=_refuse_constant)
    except (json.JSONDecodeError, UnicodeDecodeError, ValueError) as error:
        raise SessionError(f"{header_path}: not valid JSON ({error})") from None
    if not isinstance(header, dict) or any(key not in header for key in REQUIRED_HEADER):
        raise SessionError(f"{header_path}: missing fields, need {', '.join(REQUIRED_HEADER)}")
    if header["format_version"] != FORMAT_VERSION:
        raise SessionError(
            f"{header_path}: format_version {header['format_version']} is not supported "
            f"(this is {FORMAT_VERSION})"
        )
    session = Session(folder, header)
    steps_path = folder / STEPS
    if not steps_path.is_file():
        return session
    try:
        lines = steps_path.read_text(encoding="utf-8").split("\n")
    except UnicodeDecodeError as error:
        raise SessionError(f"{steps_path}: not UTF-8 text ({error.reason} at byte {error.start})") from None
    complete, tail = lines[:-1], lines[-1]  # text after the last newline was never finished
    session.truncated = bool(tail.strip())
    for number, line in enumerate(complete, start=1):
        if not line.strip():
            continue
        try:
            step = json.loads(line, parse_constant=_refuse_constant)
        except json.JSONDecodeError as error:
            raise SessionError(f"{steps_path}:{number}: not valid JSON ({error.msg})") from None
        except ValueError as error:
            raise SessionError(f"{steps_path}:{number}: {error}") from None
        record = StepRecord.from_dict(step, f"{steps_path}:{number}")
        if not math.isfinite(record.coverage):
            raise SessionError(f"{steps_path}:{number}: coverage must be a finite number")
        session.steps.append(record)
    return session
