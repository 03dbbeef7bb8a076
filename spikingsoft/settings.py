"""Config dicts -> frozen dataclasses, refusing unknown keys and values of the wrong type by name."""

from __future__ import annotations

import typing
from dataclasses import fields
from typing import Any, TypeVar

from .errors import ConfigError

T = TypeVar("T")


def tuples(v: Any) -> Any:
    """Nested lists -> nested tuples (configs arrive as lists, frozen dataclasses want tuples)."""
    return tuple(tuples(x) for x in v) if isinstance(v, (list, tuple)) else v


def _describe(tp: Any) -> str:
    """A type annotation in words, for error messages."""
    if tp is float:
        return "a number"
    if tp is int:
        return "a whole number"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    args = typing.get_args(tp)
    if typing.get_origin(tp) is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            item = _describe(args[0])
            return f"a list of {item.removeprefix('a ')}s" if args[0] in (float, int, str) else \
                f"a list whose items are each {item}"
        return f"a list of {len(args)} " + ("numbers" if all(a is float for a in args) else "values")
    return str(tp)


def _conform(v: Any, tp: Any) -> Any:
    """v checked against annotation tp (an int serves for a float; lists become tuples), or TypeError."""
    if tp is float:
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            return v  # an int stays an int, so messages show the value as the user wrote it
    elif tp is int:
        if isinstance(v, int) and not isinstance(v, bool):
            return v
    elif tp in (bool, str):
        if isinstance(v, tp):
            return v
    elif typing.get_origin(tp) is tuple:
        args = typing.get_args(tp)
        if isinstance(v, (list, tuple)):
            if len(args) == 2 and args[1] is Ellipsis:
                return tuple(_conform(x, args[0]) for x in v)
            if len(v) == len(args):
                return tuple(_conform(x, a) for x, a in zip(v, args))
    else:
        return tuples(v)  # an annotation this checker does not know: passed through
    raise TypeError


def from_dict(cls: type[T], d: dict, group: str, ignore: tuple[str, ...] = (), prefix: str | None = None,
              **fixed) -> T:
    """cls(**d, **fixed) with each value checked against its field's type (lists turned into tuples); an unknown
    key is refused naming the group's keys, a wrong value naming the type it needs.

    prefix: how keys are named in messages (`prefix.key`), `group` by default.
    """
    prefix = group if prefix is None else prefix
    known = {f.name for f in fields(cls)} - set(fixed)
    unknown = sorted(set(d) - known - set(ignore))
    if unknown:
        raise ConfigError(f"unknown {group} setting(s) {unknown}; accepted: {sorted(known)}.")
    hints = typing.get_type_hints(cls)
    kw = {}
    for k, v in d.items():
        if k not in known:
            continue
        try:
            kw[k] = _conform(v, hints[k])
        except TypeError:
            raise ConfigError(f"{prefix}.{k}={v!r} is not valid: it must be {_describe(hints[k])}.") from None
    return cls(**kw, **fixed)


def whole_number(v: Any, name: str, minimum: int | None = None) -> int:
    """v as an int, refused in one sentence when it is not a whole number (>= minimum)."""
    if isinstance(v, bool) or not isinstance(v, int) or (minimum is not None and v < minimum):
        bound = f" >= {minimum}" if minimum is not None else ""
        raise ConfigError(f"{name}={v!r} is not valid: it must be a whole number{bound}.")
    return v


def share(v: Any, name: str, note: str = "") -> float:
    """v as a share in [0, 1], refused in one sentence otherwise (`note`: said after the range, e.g. " (of ...)")."""
    if not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
        raise ConfigError(f"{name}={v!r} is not valid: it must be a share in [0, 1]{note}.")
    return float(v)
