"""A gymnasium 1.x vector env over the same batched task, for other RL libraries (SB3, CleanRL, ...).

    import gymnasium as gym
    import spikingsoft.gym_env  # registers SpikingSoft/Snake-v0
    envs = gym.make_vec("SpikingSoft/Snake-v0", num_envs=64, controller="dts", snake="3x3")

Box spaces, numpy float32 in and out. Autoreset is same-step: a finished env restarts within the step that
ended it, its last observation in `infos["final_obs"]` (rows masked by `infos["_final_obs"]`). `infos` also holds
head_distance, silence, reached, destroyed and game_time per env. Keyword overrides: `controller_params`,
`snake_params`, `env_params` (dicts of the Hydra keys), `dtype`, `device`, `compile`.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode, VectorEnv

from .cli import CONF
from .config import build_task

ENV_ID = "SpikingSoft/Snake-v0"


def compose_config(controller: str, snake: str) -> dict:
    """The project's Hydra config for a controller and snake size, as a plain dict (names checked first)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf

    from .cli import check_group_overrides
    from .errors import ConfigError

    overrides = [f"controller={controller}", f"snake={snake}"]
    msg = check_group_overrides(overrides)
    if msg:
        raise ConfigError(msg)
    if GlobalHydra.instance().is_initialized():  # inside a Hydra app: compose with its search path
        cfg = compose(config_name="config", overrides=overrides)
    else:
        with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
            cfg = compose(config_name="config", overrides=overrides)
    return OmegaConf.to_container(cfg, resolve=False)


class SnakeVectorEnv(VectorEnv):
    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 16, controller: str = "dts", snake: str = "3x3", seed: int = 0,
                 dtype: str = "float32", device: str = "cpu", compile: bool = False,
                 controller_params: dict | None = None, snake_params: dict | None = None,
                 env_params: dict | None = None):
        base = compose_config(controller, snake)
        cfg = {
            "controller": {**base["controller"], **(controller_params or {})},
            "snake": {**base["snake"], **(snake_params or {})},
            "env": {**base["env"], **(env_params or {}), "compile": compile},
            "num_envs": num_envs, "dtype": dtype, "device": device, "seed": seed,
        }
        self.task = build_task(cfg)
        self.num_envs = num_envs
        lo, hi = self.task.controller.action_bounds
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, (self.task.obs_dim,), np.float32)
        self.single_action_space = gym.spaces.Box(lo, hi, (self.task.action_dim,), np.float32)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)

    @staticmethod
    def _np(t: torch.Tensor) -> np.ndarray:
        a = t.detach().cpu().numpy()
        return a.astype(np.float32) if a.dtype.kind == "f" else a

    def _infos(self, info: dict[str, torch.Tensor]) -> dict[str, Any]:
        keys = ("head_distance", "silence", "reached", "destroyed", "game_time")
        return {k: self._np(info[k]) for k in keys}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.task.generator.manual_seed(int(seed))
        obs = self.task.reset()
        return self._np(obs), self._infos(self.task.readouts())

    def step(self, actions):
        a = torch.as_tensor(np.asarray(actions, dtype=np.float32), device=self.task.device)
        r = self.task.step(a.reshape(self.num_envs, -1))
        done = r.terminated | r.truncated
        infos = self._infos(r.info)
        obs = r.obs
        if bool(done.any()):
            infos["final_obs"] = self._np(obs)
            infos["_final_obs"] = self._np(done)
            obs = self.task.reset(done)
        return self._np(obs), self._np(r.reward), self._np(r.terminated), self._np(r.truncated), infos


def register() -> None:
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, vector_entry_point="spikingsoft.gym_env:SnakeVectorEnv")


register()
