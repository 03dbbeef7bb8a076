"""From a Hydra config (or a plain dict of the same shape) to the snake, controller, task and env.

Every user mistake raises `ConfigError` with one sentence naming the bad value and what is accepted.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any

import torch

from .controllers import make_controller
from .errors import ConfigError
from .physics import SnakeConfig
from .resources import check_memory, usable_cores
from .settings import whole_number
from .task import TargetReaching, TaskConfig

DTYPES = {"float32": torch.float32, "float64": torch.float64}


def to_dict(cfg: Any) -> dict:
    """An OmegaConf node (resolved) or a dict -> a plain dict."""
    try:
        from omegaconf import DictConfig, OmegaConf

        if isinstance(cfg, DictConfig):
            return OmegaConf.to_container(cfg, resolve=True)
    except ImportError:  # pragma: no cover
        pass
    return dict(cfg)


def dtype_of(name: str) -> torch.dtype:
    if name not in DTYPES:
        raise ConfigError(f"dtype={name!r} is not valid; accepted: {', '.join(DTYPES)}.")
    return DTYPES[name]


def device_of(name: str) -> torch.device:
    try:
        dev = torch.device(name)
    except (RuntimeError, TypeError):
        raise ConfigError(f"device={name!r} is not valid; accepted: cpu, cuda, cuda:N.") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"device={name!r} was asked for but no CUDA device is available; use device=cpu.")
    if dev.type not in ("cpu", "cuda"):
        raise ConfigError(f"device={name!r} is not supported; accepted: cpu, cuda, cuda:N.")
    return dev


def snake_config(cfg: dict) -> SnakeConfig:
    return SnakeConfig.from_dict(cfg.get("snake", {}))


def build_task(cfg: Any, num_envs: int | None = None, seed: int | None = None, **env_overrides) -> TargetReaching:
    """The batched task described by cfg (keys: controller, snake, env, num_envs, device, dtype, seed)."""
    c = to_dict(cfg)
    snake = snake_config(c)
    ctrl = dict(c.get("controller", {"name": "dts"}))
    name = ctrl.pop("name", None)
    if name is None:
        raise ConfigError("controller.name is missing; accepted: dts, torque, cpg.")
    controller = make_controller(name, snake.segments, snake.dt, **ctrl)
    env = TaskConfig.from_dict(c.get("env", {}))  # what the config says must be valid, even where overridden
    if env_overrides:
        env = dataclasses.replace(env, **env_overrides)
    num_envs = whole_number(c.get("num_envs", 16), "num_envs", 1) if num_envs is None else num_envs
    check_memory(num_envs * bytes_per_env(snake), f"num_envs={num_envs}", "use fewer snakes")
    return TargetReaching(
        snake, controller, env,
        num_envs=num_envs,
        dtype=dtype_of(c.get("dtype", "float32")),
        device=device_of(c.get("device", "cpu")),
        seed=whole_number(c.get("seed", 0), "seed") if seed is None else seed,
    )


def bytes_per_env(snake: SnakeConfig) -> int:
    """A generous estimate of the memory one simulated snake takes (float64 state, its copies in a step, readouts,
    controller and bookkeeping)."""
    state = 8 * (6 * (snake.n_elements + 1) + 12 * snake.n_elements)
    return 12 * state + 8 * 32 * snake.segments


def build_env(cfg: Any, **kw):
    """A TorchRL `SnakeEnv` over `build_task(cfg, **kw)`."""
    from .env import SnakeEnv

    return SnakeEnv(build_task(cfg, **kw))


def parallel_jobs() -> int:
    """How many jobs of this sweep run at once on this machine (joblib's n_jobs; 1 otherwise)."""
    try:
        from hydra.core.hydra_config import HydraConfig

        launcher = HydraConfig.get().launcher
        if "joblib" in str(launcher.get("_target_", "")).lower():
            n = int(launcher.get("n_jobs", -1))
            return os.cpu_count() or 1 if n < 1 else n
    except Exception:  # not under Hydra, or no launcher config
        pass
    return 1


def set_threads(cfg: Any) -> int:
    """torch.set_num_threads(cfg.threads); 'auto' shares the cores this process may use (its affinity mask and
    cgroup quota, not the machine's count) among the sweep's parallel jobs, so it never oversubscribes. The fused
    inner loop steps the batch on this many threads too. Returns it."""
    n = to_dict(cfg).get("threads", "auto")
    if n == "auto":
        n = max(1, usable_cores() // parallel_jobs())
    if not (isinstance(n, int) and n >= 1):
        raise ConfigError(f"threads={n!r} is not valid: it must be a whole number >= 1 or auto.")
    torch.set_num_threads(n)
    return n
