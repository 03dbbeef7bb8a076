"""Config dicts -> frozen dataclasses, refusing unknown keys by name."""

from __future__ import annotations

from dataclasses import fields
from typing import Any, TypeVar

from .errors import ConfigError

T = TypeVar("T")


def tuples(v: Any) -> Any:
    """Nested lists -> nested tuples (configs arrive as lists, frozen dataclasses want tuples)."""
    return tuple(tuples(x) for x in v) if isinstance(v, (list, tuple)) else v


def from_dict(cls: type[T], d: dict, group: str, ignore: tuple[str, ...] = (), **fixed) -> T:
    """cls(**d, **fixed) with lists turned into tuples; an unknown key is refused naming the group's keys."""
    known = {f.name for f in fields(cls)} - set(fixed)
    unknown = sorted(set(d) - known - set(ignore))
    if unknown:
        raise ConfigError(f"unknown {group} setting(s) {unknown}; accepted: {sorted(known)}.")
    return cls(**{k: tuples(v) for k, v in d.items() if k in known}, **fixed)
