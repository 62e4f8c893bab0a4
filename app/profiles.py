"""Perception profiles: an `MwordConfig` kept in a JSON file, for moving the console onto another
rig, camera or cloth (the thesis's first limitation: mWORD is re-tuned for every environment).

A profile is a JSON object in `MwordConfig.to_dict()`'s shape; a partial one fills the rest from the
defaults, and an unknown key or a bad value is one line naming the file and the key. Its name (the
file's stem) and the whole effective config are recorded in every session it runs
(docs/ARCHITECTURE.md, "The session record"). Ready ones live in static/profiles/.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass
from pathlib import Path

from perception import MwordConfig
from perception.errors import ConfigError

PROFILES = Path(__file__).resolve().parents[1] / "static" / "profiles"
# A profile's name is its file's stem: letters, digits, '-' and '_' only, so a name typed in the
# console can never leave the profiles folder (no '/', no '..', no hidden file).
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,63}")


@dataclass(frozen=True)
class Profile:
    name: str
    mword: MwordConfig


def load_profile(path: str | Path) -> Profile:
    path = Path(path)
    if path.is_dir():
        raise ConfigError(
            f"{path}: is a folder; give a profile's JSON file (e.g. {PROFILES}/sim-default.json)"
        )
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such profile file (ready ones are in {PROFILES})") from None
    except (OSError, UnicodeDecodeError) as error:
        raise ConfigError(f"{path}: cannot be read ({error})") from None
    except json.JSONDecodeError as error:
        raise ConfigError(f"{path}: not valid JSON ({error.msg} at line {error.lineno})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: a profile is a JSON object of MwordConfig's keys")
    return Profile(path.stem, MwordConfig.from_dict(data, str(path)))


def profile_path(name: str, folder: Path = PROFILES) -> Path:
    """The file for profile `name` in `folder`; a name that is not a plain file stem is one line."""
    if not NAME.fullmatch(name):
        raise ConfigError(
            f"profile name {name!r} is not allowed: use 1 to 64 letters, digits, '-' or '_' "
            "(starting with a letter or digit), e.g. lab-d435"
        )
    return Path(folder) / f"{name}.json"


def profile_names(folder: Path = PROFILES) -> list[str]:
    """The profiles in `folder` (file stems, sorted); none when the folder does not exist yet."""
    folder = Path(folder)
    return sorted(p.stem for p in folder.glob("*.json") if NAME.fullmatch(p.stem)) if folder.is_dir() else []


def save_profile(name: str, mword: MwordConfig, folder: Path = PROFILES) -> Profile:
    """Write `mword` as profile `name` in `folder` (the whole config, in `to_dict`'s shape) and
    read it back through `load_profile`, so what is saved is exactly what `--mword-config` loads.
    The file is replaced atomically: a reader never sees half a profile."""
    path = profile_path(name, folder)
    temporary = path.with_name(f".{path.name}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary.write_text(json.dumps(mword.to_dict(), indent=2) + "\n", encoding="utf-8")
        os.replace(temporary, path)
    except OSError as error:
        temporary.unlink(missing_ok=True)
        raise ConfigError(f"{path}: cannot be written ({error})") from None
    return load_profile(path)
