"""Shared by the entry points: refuse unknown config-group choices in one sentence, before Hydra composes."""

from __future__ import annotations

import sys
from pathlib import Path

CONF = Path(__file__).resolve().parent.parent / "conf"
GROUP_HINTS = {
    "snake": " (any other size: snake=3x3 snake.segments=M snake.nodes=N)",
}


def choices(group: str, conf: Path = CONF) -> list[str]:
    """The options of a config group, e.g. choices('controller') -> ['cpg', 'dts', 'torque']."""
    names = sorted(p.stem for p in (conf / group).glob("*.yaml"))
    return [n for n in names if n != "physics"]


def check_group_overrides(argv: list[str], conf: Path = CONF) -> str | None:
    """The first `group=value` override naming an option that does not exist, as a one-sentence error."""
    for arg in argv:
        if "=" not in arg or arg.startswith(("-", "+", "~", "hydra")):
            continue
        key, value = arg.split("=", 1)
        if "." in key or not (conf / key).is_dir():
            continue
        ok = choices(key, conf)
        for v in value.split(","):
            if v not in ok:
                return f"{key}={v} is not a known {key}; accepted: {', '.join(ok)}{GROUP_HINTS.get(key, '')}."
    return None


def guard_argv() -> None:
    """Exit with the one-sentence error if the command line names an unknown group option."""
    msg = check_group_overrides(sys.argv[1:])
    if msg:
        sys.exit(f"error: {msg}")
