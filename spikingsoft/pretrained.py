"""Trained policies shipped with the project (`pretrained/<name>/checkpoint.pt`, listed in `pretrained/INDEX.md`),
and a loader that turns any checkpoint into a plain callable policy, for the gymnasium adapter or your own loop.

    from spikingsoft.pretrained import load_policy
    policy = load_policy("dts_3x3")            # a shipped name, a run folder or a checkpoint.pt
    action = policy(obs)                       # obs (B, obs_dim) numpy or torch -> action (B, action_dim), same kind

The policy is the actor's deterministic action (the TanhNormal's mode), as `evaluate.py` plays it; the checkpoint's
observation normaliser is part of it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np
import torch

from .errors import ConfigError
from .training import checkpoint as ckpt_io

PRETRAINED = Path(__file__).resolve().parent.parent / "pretrained"
"""The shipped policies' folder (in the repository, beside `spikingsoft/`)."""


def shipped() -> list[str]:
    """Names of the shipped policies (folders of `pretrained/` holding a checkpoint.pt)."""
    if not PRETRAINED.is_dir():
        return []
    return sorted(p.parent.name for p in PRETRAINED.glob(f"*/{ckpt_io.FILENAME}"))


def resolve(name: str | Path) -> Path:
    """A shipped name (e.g. 'dts_3x3'), a run folder or a checkpoint file -> the checkpoint file."""
    p = Path(name).expanduser()
    if not p.exists() and (PRETRAINED / str(name)).is_dir():
        p = PRETRAINED / str(name)
    if not p.exists():
        names = ", ".join(shipped()) or "none"
        raise ConfigError(f"no policy named {str(name)!r}: give a run folder, a checkpoint.pt or a shipped name "
                          f"({names}).")
    return ckpt_io.resolve(p)


def load_policy(name: str | Path, device: str = "cpu") -> Callable:
    """The deterministic policy of a checkpoint as `policy(obs) -> action` (numpy in, numpy out; or torch)."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type
    from tensordict import TensorDict

    from .config import build_task
    from .training.networks import make_actor_critic

    ck = ckpt_io.load(resolve(name), map_location=device)
    cfg = ck["config"]
    task = build_task({**cfg, "device": device}, num_envs=1)
    lo, hi = task.controller.action_bounds
    ppo = cfg.get("ppo", {})
    actor, _, _ = make_actor_critic(task.obs_dim, task.action_dim, lo, hi, list(ppo.get("hidden", [64, 64])),
                                    task.dtype, task.device, obs_norm=ppo.get("obs_norm", "diag"))
    actor.load_state_dict(ck["actor"])
    actor.eval()
    dtype = task.dtype

    def policy(obs):
        as_numpy = isinstance(obs, np.ndarray)
        x = torch.as_tensor(obs, dtype=dtype, device=device)
        if x.ndim != 2 or x.shape[1] != task.obs_dim:
            raise ValueError(f"observations must be (batch, {task.obs_dim}), got {tuple(x.shape)}")
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            a = actor(TensorDict({"observation": x}, batch_size=x.shape[:1]))["action"]
        return a.cpu().numpy().astype(np.float32) if as_numpy else a

    policy.identity = ck["identity"]
    policy.config = cfg
    return policy
