"""Session folders (DESIGN.md contract 4): session.json + steps.jsonl + frames/.

Every step is appended to steps.jsonl and fsync'd before the call returns, and its frame is
written first, so a crash loses at most the step in flight. session.json is rewritten atomically
(temp file + rename) when its header changes, e.g. when the flat reference is captured.
"""

from __future__ import annotations

from perception.errors import MwordError
import json
import os
import secrets
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import cv2
import numpy as np

FORMAT_VERSION = 1
HEADER = "session.json"
STEPS = "steps.jsonl"
FRAMES = "frames"


class SessionError(MwordError, ValueError):
    """A folder that is not a readable session; the message names the file (and line)."""


def now_iso() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


def new_session_id(prefix: str) -> str:
    stamp = datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")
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
        self.header = {"format_version": FORMAT_VERSION, "id": self.folder.name, "created": now_iso(), **header}
        _write_atomic(self.folder / HEADER, json.dumps(self.header, indent=2))
        self._steps = open(self.folder / STEPS, "a", encoding="utf-8")

    def update_header(self, **changes: Any) -> None:
        self.header.update(changes)
        _write_atomic(self.folder / HEADER, json.dumps(self.header, indent=2))

    def write_frame(self, step: int, image: np.ndarray) -> str:
        relative = f"{FRAMES}/{step:04d}.jpg"
        if not cv2.imwrite(str(self.folder / relative), image, [cv2.IMWRITE_JPEG_QUALITY, 90]):
            raise OSError(f"could not write {self.folder / relative}")
        return relative

    def append_step(self, record: dict[str, Any]) -> None:
        self._steps.write(json.dumps(record) + "\n")
        self._steps.flush()
        os.fsync(self._steps.fileno())

    def close(self) -> None:
        if not self._steps.closed:
            self._steps.close()


@dataclass
class Session:
    folder: Path
    header: dict[str, Any]
    steps: list[dict[str, Any]] = field(default_factory=list)
    truncated: bool = False  # the last line was cut off (crash mid-write) and was skipped

    def frame_path(self, step: dict[str, Any]) -> Path:
        return self.folder / step["frame"]

    @property
    def coverages(self) -> list[float]:
        return [float(s["coverage"]) for s in self.steps]


REQUIRED_HEADER = ("format_version", "id", "policy", "reference_coverage")
REQUIRED_STEP = ("step", "coverage", "relative_coverage", "frame")


def load_session(folder: str | Path) -> Session:
    """Read a session folder; a partial session opens up to its last complete step."""
    folder = Path(folder)
    header_path = folder / HEADER
    if not header_path.is_file():
        raise SessionError(f"{folder}: no {HEADER} here — not a session folder")
    try:
        header = json.loads(header_path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise SessionError(f"{header_path}: not valid JSON ({error})") from None
    if not isinstance(header, dict) or any(key not in header for key in REQUIRED_HEADER):
        raise SessionError(f"{header_path}: missing fields, need {', '.join(REQUIRED_HEADER)}")
    if header["format_version"] != FORMAT_VERSION:
        raise SessionError(
            f"{header_path}: format_version {header['format_version']} is not supported (this is {FORMAT_VERSION})"
        )
    session = Session(folder, header)
    steps_path = folder / STEPS
    if not steps_path.is_file():
        return session
    lines = steps_path.read_text(encoding="utf-8").split("\n")
    complete, tail = lines[:-1], lines[-1]  # text after the last newline was never finished
    session.truncated = bool(tail.strip())
    for number, line in enumerate(complete, start=1):
        if not line.strip():
            continue
        try:
            step = json.loads(line)
        except json.JSONDecodeError as error:
            raise SessionError(f"{steps_path}:{number}: not valid JSON ({error.msg})") from None
        if not isinstance(step, dict) or any(key not in step for key in REQUIRED_STEP):
            raise SessionError(f"{steps_path}:{number}: a step needs {', '.join(REQUIRED_STEP)}")
        session.steps.append(step)
    return session
