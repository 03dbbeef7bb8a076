"""Stable-Baselines3 interop, all in one place: the optional extra (`pip install -e '.[sb3]'`).

- `vec_env.SnakeVecEnv`: the batched task as an SB3 `VecEnv` (also importable as `spikingsoft.sb3.SnakeVecEnv`);
- `trainer.SB3Trainer`: `train.py ppo=sb3`, SB3's PPO writing a train.py run folder (the baseline we measure the
  TorchRL default against), with `lean_ppo.LeanPPO`, SB3's update with less overhead per minibatch;
- `policy`: an SB3 policy exported into our checkpoint format and played without SB3 (shipped policies trained
  with SB3 load through it, so this module needs only torch).

Nothing on the default `train.py` path imports this package.
"""

from __future__ import annotations

import importlib.util

from ..errors import ConfigError

INSTALL = "pip install -e '.[sb3]'"


def require_sb3(what: str) -> None:
    """Refuse, in one sentence, `what` (e.g. "ppo=sb3") when Stable-Baselines3 is not installed."""
    if importlib.util.find_spec("stable_baselines3") is None:
        raise ConfigError(f"{what} needs Stable-Baselines3, which is not installed; install it with {INSTALL} "
                          "(or train with the default ppo=torchrl).")


def __getattr__(name: str):
    if name == "SnakeVecEnv":  # imported on use: it needs Stable-Baselines3
        from .vec_env import SnakeVecEnv

        return SnakeVecEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
