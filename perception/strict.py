"""One strict loader for every config dataclass: JSON-like data in, a frozen dataclass out.

`msgspec.convert` does the typing (nested dataclasses, lists → tuples, no str → number coercion,
errors with a path such as ``Expected `int`, got `str` - at `$.grid[1]```) and runs each
dataclass's `__post_init__` range checks. What it lacks for dataclasses is rejecting unknown keys
(it ignores them), and a misspelt key in a robot config silently keeps a default — so the key
check here walks the same type hints first.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any, TypeVar

import msgspec

from .errors import ConfigError

T = TypeVar("T")


def _dataclass_in(annotation: Any) -> list[type]:
    """Dataclass types an annotation may hold directly (through Optional/Union)."""
    if dataclasses.is_dataclass(annotation) and isinstance(annotation, type):
        return [annotation]
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        return [t for arg in typing.get_args(annotation) for t in _dataclass_in(arg)]
    return []


def _check_keys(data: Any, cls: type, path: str) -> None:
    if not isinstance(data, dict):
        return  # msgspec reports the wrong type with its path
    hints = typing.get_type_hints(cls)
    known = [f.name for f in dataclasses.fields(cls) if f.init]
    unknown = sorted(str(key) for key in data if key not in known)
    if unknown:
        raise ConfigError(
            f"unknown key{'s' if len(unknown) > 1 else ''} {', '.join(unknown)} at {path}; "
            f"known keys: {', '.join(known)}"
        )
    for name, value in data.items():
        for nested in _dataclass_in(hints[name]):
            _check_keys(value, nested, f"{path}.{name}")


def convert(data: Any, cls: type[T], source: str = "config") -> T:
    """`data` as a `cls`, or ConfigError naming `source`, the key path and the problem."""
    try:
        _check_keys(data, cls, "$")
        return msgspec.convert(data, cls, strict=True)
    except ConfigError as error:
        raise ConfigError(f"{source}: {error}") from None
    except (msgspec.ValidationError, ValueError, TypeError) as error:
        raise ConfigError(f"{source}: {error}") from None
