"""gymnasium 1.x environments over the batched task, for other RL libraries (CleanRL, gymnasium wrappers, ...).

    import gymnasium as gym
    import spikingsoft.gym_env  # registers SpikingSoft/Snake-v0
    envs = gym.make_vec("SpikingSoft/Snake-v0", num_envs=64, controller="dts", snake="3x3")   # all snakes at once
    env = gym.make("SpikingSoft/Snake-v0", controller="dts", snake="3x3")                    # one snake

Box spaces, numpy float32 in and out; observation (obs_dim,) and action (action_dim,) per snake as in
`spikingsoft.task` (23 and 6 for dts 3x3), reward the paper's r1 + r2 + r3 + r4 (unscaled), one step = 0.5 s.

The vector env steps every snake in one batched call. Autoreset follows gymnasium's modes
(https://farama.org/Vector-Autoreset-Mode):

- `autoreset_mode="next_step"` (default, what gymnasium's vector wrappers expect): the step that ends an episode
  returns its last observation and `infos` of that episode; the next step restarts that snake (its action is
  ignored) and returns the fresh observation with reward 0 and terminated = truncated = False.
- `autoreset_mode="same_step"`: a finished snake restarts within the step that ended it; the returned observation
  and `infos` are the fresh episode's, the ended episode's are in `infos["final_obs"]` ((num_envs, obs_dim) float32)
  and `infos["final_info"]`, rows masked by `infos["_final_obs"]` / `infos["_final_info"]`.

`infos` holds per snake head_distance (m), silence (fraction of silent neuron-substeps in the last step), reached,
destroyed and game_time (s, time of the first touch; 0 until then), each with its `_key` mask (all True).
Keyword overrides: `controller_params`, `snake_params`, `env_params` (dicts of the Hydra keys), `dtype`, `device`,
`compile`.

`render_mode="rgb_array"` (both envs; `render_size` pixels square, default 256) makes `render()` return the picture
of the snake now, (H, W, 3) uint8 (the vector env: a tuple of one per snake), drawn by `spikingsoft.render`: the
training disk from above, the target at its true radius, the head's path since the reset, the body, the sim time
and the segment torques. One frame per step, `metadata["render_fps"]` = the control rate (2 per second), so
`gymnasium.wrappers.RecordVideo` (single env) and `gymnasium.wrappers.vector.RecordVideo` film episodes in real
time (they need moviepy: the `video` extra). Without a render mode nothing is drawn or kept.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode, VectorEnv

from .cli import CONF
from .config import build_task
from .errors import ConfigError
from .task import TargetReaching

ENV_ID = "SpikingSoft/Snake-v0"
RENDER_MODES = ["rgb_array"]
INFO_KEYS = ("head_distance", "silence", "reached", "destroyed", "game_time")


def compose_config(controller: str, snake: str, overrides: list[str] | tuple[str, ...] = ()) -> dict:
    """The project's Hydra config for a controller and snake size (and more Hydra `overrides`, e.g. ["ppo=sb3"]),
    as a plain dict (names checked first)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf

    from .cli import check_group_overrides

    overrides = [f"controller={controller}", f"snake={snake}", *overrides]
    msg = check_group_overrides(overrides)
    if msg:
        raise ConfigError(msg)
    if GlobalHydra.instance().is_initialized():  # inside a Hydra app: compose with its search path
        cfg = compose(config_name="config", overrides=overrides)
    else:
        with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
            cfg = compose(config_name="config", overrides=overrides)
    return OmegaConf.to_container(cfg, resolve=False)


def task_config(num_envs: int = 16, controller: str = "dts", snake: str = "3x3", seed: int = 0,
                dtype: str = "float32", device: str = "cpu", compile: bool = False,
                controller_params: dict | None = None, snake_params: dict | None = None,
                env_params: dict | None = None) -> dict:
    """The run config (controller, snake, env, num_envs, dtype, device, seed) of the project's configs plus
    keyword overrides: what `make_task` builds, and what an exported checkpoint records."""
    base = compose_config(controller, snake)
    return {
        "controller": {**base["controller"], **(controller_params or {})},
        "snake": {**base["snake"], **(snake_params or {})},
        "env": {**base["env"], **(env_params or {}), "compile": compile},
        "num_envs": num_envs, "dtype": dtype, "device": device, "seed": seed,
    }


def make_task(*args: Any, **kw: Any) -> TargetReaching:
    """The batched task of `num_envs` snakes (arguments as `task_config`)."""
    return build_task(task_config(*args, **kw))


def spaces(task: TargetReaching) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    """(observation, action) Box spaces of one snake."""
    lo, hi = task.controller.action_bounds
    obs = gym.spaces.Box(-np.inf, np.inf, (task.obs_dim,), np.float32)
    act = gym.spaces.Box(lo, hi, (task.action_dim,), np.float32)
    return obs, act


def to_numpy(t: torch.Tensor) -> np.ndarray:
    """A tensor as numpy, floating point as float32."""
    a = t.detach().cpu().numpy()
    return a.astype(np.float32) if a.dtype.kind == "f" else a


def batch_infos(task: TargetReaching) -> dict[str, np.ndarray]:
    """The INFO_KEYS readouts of every snake, (num_envs,) arrays, each with gymnasium's `_key` mask."""
    info = task.readouts()
    out: dict[str, np.ndarray] = {}
    for k in INFO_KEYS:
        out[k] = to_numpy(info[k])
        out["_" + k] = np.ones(task.num_envs, dtype=bool)
    return out


def check_render(render_mode: str | None, render_size: int) -> None:
    """ConfigError (one sentence) for a render mode or size the envs cannot draw."""
    if render_mode is None:
        return
    if render_mode not in RENDER_MODES:
        raise ConfigError(f"render_mode={render_mode!r} is not supported; accepted: None, 'rgb_array'.")
    from .render import check_pixels

    check_pixels(render_size, "render_size")


def painter(task: TargetReaching, render_mode: str | None, render_size: int):
    """The `render.LivePainter` of an env asked for `render_mode` (None: no painter, nothing drawn or kept)."""
    if render_mode is None:
        return None
    from .render import LivePainter

    return LivePainter(task, render_size)


def _metadata(base: dict, task: TargetReaching) -> dict:
    return {**base, "render_fps": task.cfg.control_hz}


def _autoreset_mode(mode: str | AutoresetMode) -> AutoresetMode:
    """An AutoresetMode, or its name in any spelling ("next_step", "NextStep", "NEXT_STEP")."""
    modes = {"nextstep": AutoresetMode.NEXT_STEP, "samestep": AutoresetMode.SAME_STEP}
    key = (mode.value if isinstance(mode, AutoresetMode) else str(mode)).replace("_", "").lower()
    if key not in modes:
        raise ConfigError(f"autoreset_mode={mode!r} is not supported; accepted: next_step, same_step.")
    return modes[key]


class SnakeVectorEnv(VectorEnv):
    """`num_envs` snakes stepped together (module docstring for spaces, autoreset and infos)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": RENDER_MODES, "render_fps": 2.0}

    def __init__(self, num_envs: int = 16, controller: str = "dts", snake: str = "3x3", seed: int = 0,
                 autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP, render_mode: str | None = None,
                 render_size: int = 256, **task_kw: Any):
        self.autoreset_mode = _autoreset_mode(autoreset_mode)
        check_render(render_mode, render_size)
        self.task = make_task(num_envs, controller, snake, seed, **task_kw)
        self.metadata = _metadata({**type(self).metadata, "autoreset_mode": self.autoreset_mode}, self.task)
        self.render_mode = render_mode
        self._painter = painter(self.task, render_mode, render_size)
        self.num_envs = num_envs
        self.single_observation_space, self.single_action_space = spaces(self.task)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)
        self._pending = np.zeros(num_envs, dtype=bool)  # NEXT_STEP: snakes to restart at the next step

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.task.generator.manual_seed(int(seed))
        obs = self.task.reset()
        self._pending[:] = False
        if self._painter is not None:
            self._painter.update()
        return to_numpy(obs), batch_infos(self.task)

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One (H, W, 3) uint8 picture per snake (render_mode "rgb_array"), or None without a render mode."""
        return None if self._painter is None else tuple(self._painter.frames())

    def step(self, actions):
        a = torch.as_tensor(np.asarray(actions, dtype=np.float32), device=self.task.device)
        r = self.task.step(a.reshape(self.num_envs, -1))
        obs, rew = to_numpy(r.obs), to_numpy(r.reward)
        term, trunc = to_numpy(r.terminated), to_numpy(r.truncated)
        done = term | trunc
        paint = self._painter
        if paint is not None:
            paint.update(False)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            restart = self._pending.copy()
            if restart.any():  # these snakes were stepped from their last state; that step is discarded
                fresh = to_numpy(self.task.reset(torch.from_numpy(restart)))
                obs[restart] = fresh[restart]
                rew[restart], term[restart], trunc[restart] = 0.0, False, False
                if paint is not None:
                    paint.update(restart)
            self._pending = term | trunc
            return obs, rew, term, trunc, batch_infos(self.task)
        final_info = batch_infos(self.task)
        if done.any():
            obs = to_numpy(self.task.reset(torch.from_numpy(done)))
            if paint is not None:
                paint.update(done)
        infos: dict[str, Any] = batch_infos(self.task)
        if done.any():
            infos.update(final_obs=to_numpy(r.obs), _final_obs=done, final_info=final_info, _final_info=done)
        return obs, rew, term, trunc, infos


class SingleSnakeEnv(gym.Env):
    """One snake as a gymnasium.Env (`gym.make("SpikingSoft/Snake-v0", ...)`); the same task with num_envs = 1.

    `info` holds the INFO_KEYS readouts as Python scalars. Episodes end with terminated (touched or destroyed) or
    truncated (the time limit, `env_params={"time_limit": ...}`, 50 s by default).
    """

    metadata = {"render_modes": RENDER_MODES, "render_fps": 2.0}

    def __init__(self, controller: str = "dts", snake: str = "3x3", seed: int = 0, render_mode: str | None = None,
                 render_size: int = 256, **task_kw: Any):
        check_render(render_mode, render_size)
        self.task = make_task(1, controller, snake, seed, **task_kw)
        self.metadata = _metadata(type(self).metadata, self.task)
        self.render_mode = render_mode
        self._painter = painter(self.task, render_mode, render_size)
        self.observation_space, self.action_space = spaces(self.task)

    def render(self) -> np.ndarray | None:
        """The (H, W, 3) uint8 picture of the snake now (render_mode "rgb_array"), or None without a render mode."""
        return None if self._painter is None else self._painter.frame(0)

    def _info(self) -> dict[str, Any]:
        return {k: v[0].item() for k, v in batch_infos(self.task).items() if not k.startswith("_")}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.task.generator.manual_seed(int(seed))
        obs = self.task.reset()
        if self._painter is not None:
            self._painter.update()
        return to_numpy(obs)[0], self._info()

    def step(self, action):
        a = torch.as_tensor(np.asarray(action, dtype=np.float32), device=self.task.device)
        r = self.task.step(a.reshape(1, -1))
        if self._painter is not None:
            self._painter.update(False)
        return (to_numpy(r.obs)[0], float(r.reward[0]), bool(r.terminated[0]), bool(r.truncated[0]), self._info())


def register() -> None:
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="spikingsoft.gym_env:SingleSnakeEnv",
                     vector_entry_point="spikingsoft.gym_env:SnakeVectorEnv")


register()
