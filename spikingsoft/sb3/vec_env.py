"""A Stable-Baselines3 `VecEnv` over the batched task: every snake stepped in one call, in one process.

    from stable_baselines3 import PPO
    from spikingsoft.sb3 import SnakeVecEnv
    env = SnakeVecEnv(num_envs=64, controller="dts", snake="3x3")
    PPO("MlpPolicy", env).learn(100_000)

SB3's conventions: `step` returns (obs (num_envs, obs_dim) float32, rewards (num_envs,) float32, dones (num_envs,)
bool, infos: a list of num_envs dicts); a finished snake restarts within the step that ended it, its last
observation in `infos[i]["terminal_observation"]` and `infos[i]["TimeLimit.truncated"]` True when the time limit
(not a touch or a destruction) ended it. Each info also holds head_distance, silence, reached, destroyed and
game_time. `bootstrap_touch=True` marks a touch like a time-out (`TimeLimit.truncated` True), so that SB3
bootstraps the touching step's return from the value of its last observation instead of ending it at 0 (a
destruction still ends at 0). `seed(s)` picks the targets of the next reset. Works under `VecNormalize`, `VecMonitor` and the other
VecEnv wrappers. Keyword arguments as `spikingsoft.gym_env.make_task` (controller_params, snake_params,
env_params, dtype, device, compile). Needs the `sb3` extra (`pip install -e '.[sb3]'`).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
import torch

from ..gym_env import INFO_KEYS, batch_infos, make_task, spaces, to_numpy
from ..task import TargetReaching

try:
    from stable_baselines3.common.vec_env import VecEnv
except ImportError as e:  # pragma: no cover - exercised only without the extra
    raise ImportError("spikingsoft.sb3 needs Stable-Baselines3: pip install -e '.[sb3]'") from e


class SnakeVecEnv(VecEnv):
    """`num_envs` snakes as one SB3 VecEnv (module docstring for the step contract)."""

    def __init__(self, num_envs: int = 16, controller: str = "dts", snake: str = "3x3", seed: int = 0, *,
                 task: TargetReaching | None = None, bootstrap_touch: bool = False, **task_kw: Any):
        """`task`: an already built task (e.g. `config.build_task(run_cfg)`), used instead of the other arguments.
        `bootstrap_touch`: report a touch as a time-out to SB3 (module docstring)."""
        self.bootstrap_touch = bool(bootstrap_touch)
        self.task = make_task(num_envs, controller, snake, seed, **task_kw) if task is None else task
        self.render_mode = None
        obs_space, act_space = spaces(self.task)
        super().__init__(self.task.num_envs, obs_space, act_space)
        self._actions: torch.Tensor | None = None

    # --- the VecEnv contract ------------------------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        if self._seeds[0] is not None:  # VecEnv.seed(s) gives s, s+1, ...; one generator serves all snakes
            self.task.generator.manual_seed(int(self._seeds[0]))
        self._reset_seeds()
        self._reset_options()
        return to_numpy(self.task.reset())

    def step_async(self, actions: np.ndarray) -> None:
        a = torch.as_tensor(np.asarray(actions, dtype=np.float32), device=self.task.device)
        self._actions = a.reshape(self.num_envs, -1)

    def step_wait(self):
        r = self.task.step(self._actions)
        obs, term, trunc = to_numpy(r.obs), to_numpy(r.terminated), to_numpy(r.truncated)
        done = term | trunc
        cols = batch_infos(self.task)
        infos: list[dict[str, Any]] = [{k: cols[k][i].item() for k in INFO_KEYS} for i in range(self.num_envs)]
        if done.any():
            bootstrap = trunc | (self.bootstrap_touch & cols["reached"] & ~cols["destroyed"])
            for i in np.flatnonzero(done):
                infos[i]["terminal_observation"] = obs[i].copy()
                infos[i]["TimeLimit.truncated"] = bool(bootstrap[i])
            obs = to_numpy(self.task.reset(torch.from_numpy(done)))
        return obs, to_numpy(r.reward), done, infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        return [getattr(self, method_name)(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]
