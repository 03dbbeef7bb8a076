"""Checkpoints: written atomically (temp file + rename), found from a run folder or a file, checked against the
run that wants them."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from ..errors import ConfigError
from ..files import save_torch

FILENAME = "checkpoint.pt"
REQUIRED = ("identity", "config", "actor")
"""Keys every checkpoint holds (see `Trainer.state`)."""


def save_atomic(obj: Any, path: str | Path) -> Path:
    """torch.save to a temp file in the same folder, fsync, then rename over `path`: never a half-written file; a
    failed write raises WriteError (files.save_torch). The folder must exist."""
    return save_torch(obj, path)


def resolve(path: str | Path) -> Path:
    """A checkpoint file from a file path or a run folder (its checkpoint.pt)."""
    p = Path(path).expanduser()
    if p.is_dir():
        p = p / FILENAME
    if not p.is_file():
        raise ConfigError(f"no checkpoint at {str(path)!r}: give a run folder holding {FILENAME} or the file itself.")
    return p


def load(path: str | Path, map_location: str | torch.device = "cpu") -> dict:
    """Load a checkpoint; an unreadable file is refused in one sentence."""
    p = resolve(path)
    try:
        ckpt = torch.load(p, map_location=map_location, weights_only=False)
    except Exception as e:  # corrupt, truncated, not a torch file
        raise ConfigError(f"checkpoint {str(p)!r} cannot be read ({type(e).__name__}); it is not a SpikingSoft "
                          "checkpoint or it is damaged.") from None
    missing = [k for k in REQUIRED if not (isinstance(ckpt, dict) and k in ckpt)]
    if missing:
        raise ConfigError(f"{str(p)!r} is not a SpikingSoft checkpoint (it lacks {', '.join(missing)}); give the "
                          f"{FILENAME} of a run folder written by train.py.")
    ckpt["path"] = str(p)
    return ckpt


def identity(cfg: dict) -> dict:
    """What a checkpoint must share with the run that loads it."""
    s = cfg["snake"]
    return {"controller": cfg["controller"]["name"], "snake": f"{s['segments']}x{s['nodes']}"}


IDENTITY_OVERRIDES = ("controller", "controller.name", "snake", "snake.segments", "snake.nodes")
"""Command-line keys that name a checkpoint's identity: given with a checkpoint, they must match it."""


def asked_identity(over: dict[str, str], c: dict) -> dict:
    """The identity (controller, snake) the command line's overrides `over` ask of a checkpoint, from the composed
    config c; empty where the command names neither."""
    asked = {k.split(".")[0] for k in over if k in IDENTITY_OVERRIDES}
    return {k: v for k, v in identity(c).items() if k in asked}


def check_compatible(ckpt: dict, wanted: dict) -> None:
    """Refuse a checkpoint of another controller or snake size, in one sentence."""
    have = ckpt["identity"]
    diff = [k for k in ("controller", "snake") if k in wanted and wanted[k] != have.get(k)]
    if diff:
        theirs = " ".join(f"{k}={have.get(k)}" for k in ("controller", "snake"))
        ours = " ".join(f"{k}={wanted[k]}" for k in diff)
        raise ConfigError(f"checkpoint {ckpt.get('path', '')!r} was trained with {theirs}, but this run asks for "
                          f"{ours}; use a matching checkpoint or drop the override.")
