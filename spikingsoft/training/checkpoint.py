"""Checkpoints: written atomically (temp file + rename), found from a run folder or a file, loaded as data, checked
against the run that wants them.

A checkpoint is a file users hand each other, so it is never unpickled blindly: `load` reads it with
`torch.load(weights_only=True)`, which rebuilds tensors, plain containers and numbers only, plus the few numpy
types in `SAFE_GLOBALS` (a `ppo=sb3` checkpoint keeps numpy's RNG state as arrays). A file that names any other
Python object (a class, a function such as `os.system`) is refused in one sentence and nothing in it runs.
"""

from __future__ import annotations

import math
import pickle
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


def safe_globals() -> list:
    """What `load` lets a checkpoint name beyond tensors and plain containers: numpy's array and dtype and the
    function that rebuilds an array (under numpy 2's and numpy 1's module names), nothing that runs code."""
    import numpy as np

    rebuild = np._core.multiarray._reconstruct if hasattr(np, "_core") else np.core.multiarray._reconstruct
    return [np.ndarray, np.dtype, rebuild, (rebuild, "numpy.core.multiarray._reconstruct"),
            *(type(np.dtype(t)) for t in ("uint32", "float32", "float64", "int64", "bool"))]


def read_data(path: str | Path, map_location: str | torch.device = "cpu") -> Any:
    """`torch.load` of `path` as data (weights_only, `safe_globals`): the object, or ConfigError in one sentence
    when the file is not a torch file, is damaged, or names Python objects that could run code (not loaded)."""
    p = Path(path)
    try:
        with torch.serialization.safe_globals(safe_globals()):
            return torch.load(p, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError:
        try:  # reads the pickle's opcodes, runs nothing
            names = [n for n in torch.serialization.get_unsafe_globals_in_checkpoint(p)]
        except Exception:
            names = []
        if not names:  # not a torch file, or damaged
            raise ConfigError(f"{str(p)!r} cannot be read (UnpicklingError); it is not a SpikingSoft checkpoint or it "
                              "is damaged.") from None
        raise ConfigError(f"{str(p)!r} was not loaded: it names Python objects ({', '.join(names)}) beyond the "
                          "tensors and plain data a SpikingSoft checkpoint holds, and unpickling them could run "
                          "code.") from None
    except Exception as e:  # corrupt, truncated, not a torch file
        raise ConfigError(f"{str(p)!r} cannot be read ({type(e).__name__}); it is not a SpikingSoft checkpoint or "
                          "it is damaged.") from None


def load(path: str | Path, map_location: str | torch.device = "cpu") -> dict:
    """Load a checkpoint as data (`read_data`); an unreadable or unsafe file is refused in one sentence."""
    p = resolve(path)
    ckpt = read_data(p, map_location)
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


def nonfinite(tree: Any, prefix: str = "") -> list[str]:
    """The names (dotted keys) of the floating-point tensors in a nested dict/list of tensors that hold a NaN or an
    infinity."""
    if isinstance(tree, torch.Tensor):
        return [prefix] if tree.is_floating_point() and not bool(torch.isfinite(tree).all()) else []
    if isinstance(tree, float):
        return [prefix] if not math.isfinite(tree) else []
    if isinstance(tree, dict):
        items = tree.items()
    elif isinstance(tree, (list, tuple)):
        items = enumerate(tree)
    else:
        return []
    return [n for k, v in items for n in nonfinite(v, f"{prefix}.{k}" if prefix else str(k))]


def check_finite(ckpt: dict) -> None:
    """Refuse, in one sentence naming the file, a checkpoint whose policy (actor parameters and normaliser
    statistics) holds NaN or infinite values: it cannot act."""
    actor = dict(ckpt.get("actor", {}))
    if ckpt.get("config", {}).get("sb3", {}).get("exploration") == "gsde":
        actor.pop("log_std", None)  # NaN by design: gSDE's noise is a matrix SB3 keeps (sb3.policy.export_checkpoint)
    bad = nonfinite(actor)
    if bad:
        shown = ", ".join(bad[:3]) + (f" and {len(bad) - 3} more" if len(bad) > 3 else "")
        raise ConfigError(f"checkpoint {ckpt.get('path', '')!r} holds non-finite policy values (in {shown}): its "
                          "training diverged before it was written, so it cannot be played; use an earlier "
                          "snapshot or retrain with a smaller ppo.lr.")
