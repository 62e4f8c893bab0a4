"""Perception profiles: an `MwordConfig` kept in a JSON file, for moving the console onto another
rig, camera or cloth (the thesis's first limitation: mWORD is re-tuned for every environment).

A profile is a JSON object in `MwordConfig.to_dict()`'s shape; a partial one fills the rest from the
defaults, and an unknown key or a bad value is one line naming the file and the key. Its name (the
file's stem) and the whole effective config are recorded in every session it runs
(docs/ARCHITECTURE.md, "The session record"). Ready ones live in static/profiles/.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from perception import MwordConfig
from perception.errors import ConfigError

PROFILES = Path(__file__).resolve().parents[1] / "static" / "profiles"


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
