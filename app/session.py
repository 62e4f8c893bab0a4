"""Session folders on disk: session.json + steps.jsonl + frames/ (docs/ARCHITECTURE.md, "The
session record"; the schema is `app.records`).

Every write is all-or-nothing, because a lab must be able to trust what a session says happened:
- a step is one `write` of its whole line on an append-only descriptor, then fsync; if that fails
  (disk full, file-size limit) the file is cut back to its last complete line and `RecordError` is
  raised, so a step is never half on disk, never renumbered and never written twice;
- a frame is created exclusively (a step's picture is never overwritten);
- session.json is rewritten through a temporary file and a rename; a failed rewrite removes the
  temporary file and leaves the previous header in place;
- a writer that fails while creating its folder removes what it created.
Reading is strict: a field of the wrong type or out of range is one `SessionError` naming the file
and the field; a partial session opens up to its last complete step.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import shutil
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import msgspec
import numpy as np

from perception.errors import ConfigError, MwordError
from robot.geometry import CameraIntrinsics
from robot.image_files import encode_image

from .records import (
    READABLE_VERSIONS,
    Outcome,
    SessionHeader,
    StepRecord,
    upgrade_v1_header,
)

HEADER = "session.json"
STEPS = "steps.jsonl"
FRAMES = "frames"


def _plain_number(value: Any) -> Any:
    """numpy scalars (what perception and geometry compute) as the Python numbers JSON holds."""
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} cannot be stored in a session record")


_ENCODER = msgspec.json.Encoder(enc_hook=_plain_number)


class SessionError(MwordError, ValueError):
    """A folder that is not a readable session; the message names the file (and line or field)."""


class RecordError(MwordError, OSError):
    """Something that happened could not be written down (disk full, file-size limit); the session
    on disk is still consistent up to its last complete record."""


def now_iso() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def new_session_id(prefix: str) -> str:
    stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    return f"{stamp}-{prefix}-{secrets.token_hex(2)}"


def _write_atomic(path: Path, data: bytes) -> None:
    temporary = path.with_name(f".{path.name}.tmp")
    try:
        with open(temporary, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        temporary.replace(path)
    except OSError:
        with contextlib.suppress(OSError):
            temporary.unlink()
        raise


def _encode_header(header: SessionHeader) -> bytes:
    return msgspec.json.format(_ENCODER.encode(header), indent=2)


class SessionWriter:
    """Creates the folder, appends steps and frames, rewrites the header; see the module docstring."""

    def __init__(self, folder: Path, header: SessionHeader) -> None:
        self.folder = Path(folder)
        if (self.folder / STEPS).exists():
            raise SessionError(f"{self.folder} already holds a session; choose another --out folder")
        created = not self.folder.exists()
        self.header = header
        try:
            (self.folder / FRAMES).mkdir(parents=True, exist_ok=True)
            _write_atomic(self.folder / HEADER, _encode_header(header))
            self._steps = os.open(self.folder / STEPS, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        except OSError as error:
            if created:
                shutil.rmtree(self.folder, ignore_errors=True)
            raise RecordError(
                f"could not create the session in {self.folder}: {error.strerror or error}"
            ) from None
        self._good_size = 0  # bytes of complete lines in steps.jsonl

    def update_header(self, **changes: Any) -> None:
        """Rewrite session.json with `changes`; the in-memory header changes only once it is on disk."""
        header = msgspec.structs.replace(self.header, **changes)
        try:
            _write_atomic(self.folder / HEADER, _encode_header(header))
        except OSError as error:
            raise RecordError(f"could not rewrite {HEADER}: {error.strerror or error}") from None
        self.header = header

    def write_frame(self, step: int, image: np.ndarray) -> str:
        """The step's frame as a JPEG; a file already there is an error, never overwritten."""
        relative = f"{FRAMES}/{step:04d}.jpg"
        data = encode_image(image, ".jpg", relative, quality=90)
        path = self.folder / relative
        try:
            with open(path, "xb") as handle:
                handle.write(data)
        except FileExistsError:
            raise OSError(f"{relative} already exists; a frame is never overwritten") from None
        except OSError:
            with contextlib.suppress(OSError):
                path.unlink()
            raise
        return relative

    def remove_frame(self, relative: str) -> None:
        with contextlib.suppress(OSError):
            (self.folder / relative).unlink()

    def append_step(self, record: StepRecord) -> None:
        line = _ENCODER.encode(record) + b"\n"
        try:
            written = 0
            while written < len(line):  # a short write is followed by the one that says why
                done = os.write(self._steps, line[written:])
                if done == 0:
                    raise OSError(f"the disk took {written} of {len(line)} bytes and no more")
                written += done
            os.fsync(self._steps)
        except OSError as error:
            with contextlib.suppress(OSError):
                os.ftruncate(self._steps, self._good_size)
            raise RecordError(
                f"step {record.step} could not be recorded: {error.strerror or error}"
            ) from None
        self._good_size += len(line)

    def finish(self, outcome: Outcome) -> None:
        """The header rewritten with how the trial ended; a reader that finds no `outcome` knows
        the session was cut off."""
        self.update_header(outcome=outcome)

    def close(self) -> None:
        if self._steps >= 0:
            os.close(self._steps)
            self._steps = -1

    def discard(self) -> None:
        """Remove a session that never recorded a step (its trial failed to start)."""
        self.close()
        shutil.rmtree(self.folder, ignore_errors=True)


@dataclass
class Session:
    folder: Path
    header: SessionHeader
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
    def outcome(self) -> Outcome | None:
        """How the trial ended (None: cut off, or still running)."""
        return self.header.outcome


def _refuse_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number a session may hold")


def _parse(data: bytes, where: str) -> Any:
    """Bytes → JSON values: UTF-8, no NaN or Infinity, not absurdly deep."""
    try:
        return json.loads(data.decode("utf-8"), parse_constant=_refuse_constant)
    except UnicodeDecodeError as error:
        raise SessionError(f"{where}: not UTF-8 text ({error.reason} at byte {error.start})") from None
    except json.JSONDecodeError as error:
        raise SessionError(f"{where}: not valid JSON ({error.msg})") from None
    except ValueError as error:
        raise SessionError(f"{where}: {error}") from None
    except RecursionError:
        raise SessionError(f"{where}: nested too deeply to be a session record") from None


def _convert(raw: Any, where: str, type: Any) -> Any:
    """JSON values → the record `type`, strictly: the error names the field (`$.outcome.steps`)."""
    try:
        return msgspec.convert(raw, type, strict=True)
    except msgspec.ValidationError as error:
        raise SessionError(f"{where}: {error}") from None
    except RecursionError:
        raise SessionError(f"{where}: nested too deeply to be a session record") from None


def read_header(path: Path) -> SessionHeader:
    """session.json of any readable format version, as format 2."""
    if path.is_dir():
        raise SessionError(f"{path}: is a folder, not a {HEADER} file")
    try:
        data = path.read_bytes()
    except OSError as error:
        raise SessionError(f"{path}: cannot be read ({error.strerror or error})") from None
    raw = _parse(data, str(path))
    if not isinstance(raw, dict):
        raise SessionError(f"{path}: a session header must be a JSON object")
    version = raw.get("format_version")
    if version not in READABLE_VERSIONS or isinstance(version, bool):
        readable = " or ".join(str(v) for v in READABLE_VERSIONS)
        raise SessionError(f"{path}: format_version {version!r} is not one this version reads ({readable})")
    if version == 1:
        raw = upgrade_v1_header(raw)
    header: SessionHeader = _convert(raw, str(path), SessionHeader)
    if header.camera is not None:  # as plausible as any camera's, or nothing sizes itself after it
        try:
            CameraIntrinsics.from_dict(
                msgspec.structs.asdict(header.camera.intrinsics), f"{path}: camera.intrinsics"
            )
        except ConfigError as error:
            raise SessionError(str(error)) from None
    return header


def load_session(folder: str | Path) -> Session:
    """Read a session folder; a partial session opens up to its last complete step."""
    folder = Path(folder)
    if not folder.exists():
        raise SessionError(f"{folder}: no such folder — not a session folder")
    if not folder.is_dir():
        raise SessionError(f"{folder}: is a file, not a session folder (one holds {HEADER})")
    header_path = folder / HEADER
    if not header_path.exists():
        raise SessionError(f"{folder}: no {HEADER} here — not a session folder")
    session = Session(folder, read_header(header_path))
    steps_path = folder / STEPS
    if not steps_path.is_file():
        return session
    try:
        lines = steps_path.read_bytes().split(b"\n")
    except OSError as error:
        raise SessionError(f"{steps_path}: cannot be read ({error.strerror or error})") from None
    complete, tail = lines[:-1], lines[-1]  # text after the last newline was never finished
    session.truncated = bool(tail.strip())
    for number, line in enumerate(complete, start=1):
        if line.strip():
            where = f"{steps_path}:{number}"
            session.steps.append(_convert(_parse(line, where), where, StepRecord))
    return session
