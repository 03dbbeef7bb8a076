"""TorchRL environment for the paper's target-reaching task (`batch_size = [num_envs]`, one snake per env).

Keys (all batch first, (num_envs, ...)):

| key | shape | |
|---|---|---|
| `action` | (B, A) | the controller's action, bounded (dts: (μ_s, σ_s) in [-3.25, 3.25]; torque: Γ_s; cpg: tonic inputs) |
| `observation` | (B, 2·(m·n+1) + k) | target − node x, target − node y, then the controller's k extra values |
| `head_distance`, `silence`, `active_substeps`, `game_time`, `time` | (B, 1) | head-target distance (m); fraction of silent (substep, segment) pairs among the substeps played in the step; substeps played before a touch or destruction froze the snake; time of first touch (s); episode time (s) |
| `effort`, `work` | (B, 1) | sum of \|Γ_s\| over the (substep, segment) pairs played in the step (N·m); absolute work of the segment torques in the step (J, `LoopState.work`) |
| `reached`, `destroyed` | (B, 1) bool | |
| `target` | (B, 2) | |
| `node_positions` | (B, m·n+1, 3) | lab frame |
| `torque` | (B, m) | the last substep's segment torques |
| dts only: `membrane`, `spikes`, `u_n`, `u_p` | (B, m) | |
| `reward` | (B, 1) | r1 + r2 + r3 + r4 (spikingsoft.task) |
| `done`, `terminated`, `truncated` | (B, 1) bool | terminated: touched or destroyed; truncated: time limit |

Partial resets go through the `"_reset"` mask: only the finished snakes restart, the others continue untouched.

`SnakeEnv(task, from_pixels=True)` adds `pixels` (B, H, W, 3) uint8 (`pixels_size` square, default 256): each
snake's picture after the reset or step, drawn by `spikingsoft.render.LivePainter` (the training disk from above,
target, head path since the reset, body, sim time, torque bars), for TorchRL's `VideoRecorder` transform and
loggers. Without it (the default, and training's) nothing is drawn or kept.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from .task import TargetReaching

class SnakeEnv(EnvBase):
    """A batched TorchRL env over a `TargetReaching` task; `from_pixels`: a `pixels` key too (module docstring)."""

    def __init__(self, task: TargetReaching, from_pixels: bool = False, pixels_size: int = 256):
        super().__init__(device=task.device, batch_size=torch.Size([task.num_envs]))
        self.task = task
        self.painter = None
        if from_pixels:
            from .render import LivePainter, check_pixels

            self.painter = LivePainter(task, check_pixels(pixels_size, "pixels_size"))
        B, dtype = task.num_envs, task.dtype
        lo, hi = task.controller.action_bounds
        self.action_spec = Bounded(low=lo, high=hi, shape=(B, task.action_dim), dtype=dtype, device=self.device)
        readouts = task.readouts()
        leaves = {"observation": Unbounded((B, task.obs_dim), dtype=dtype, device=self.device)}
        for key, value in readouts.items():
            shape = (B, 1) if value.ndim == 1 else tuple(value.shape)
            if value.dtype == torch.bool:
                leaves[key] = Categorical(2, shape, dtype=torch.bool, device=self.device)
            else:
                leaves[key] = Unbounded(shape, dtype=dtype, device=self.device)
        if self.painter is not None:
            leaves["pixels"] = Bounded(low=0, high=255, shape=(B, *self.painter.shape), dtype=torch.uint8,
                                       device=self.device)
        self.observation_spec = Composite(leaves, shape=(B,))
        self.reward_spec = Unbounded((B, 1), dtype=dtype, device=self.device)
        flag = lambda: Categorical(2, (B, 1), dtype=torch.bool, device=self.device)
        self.full_done_spec = Composite(done=flag(), terminated=flag(), truncated=flag(), shape=(B,))

    def _pack(self, obs: torch.Tensor, readouts: dict[str, torch.Tensor], reset=False) -> dict[str, torch.Tensor]:
        """The observation keys; `reset`: the (B,) mask of snakes just restarted (None: all), False after a step."""
        out = {"observation": obs}
        for key, value in readouts.items():
            out[key] = value[:, None] if value.ndim == 1 else value
        if self.painter is not None:
            self.painter.update(reset if reset is None or reset is False else reset.cpu().numpy())
            out["pixels"] = torch.from_numpy(self.painter.frames()).to(self.device)
        return out

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(self.task.num_envs)
        obs = self.task.reset(mask)
        B = self.task.num_envs
        false = torch.zeros(B, 1, dtype=torch.bool, device=self.device)
        out = self._pack(obs, self.task.readouts(), mask)
        out.update(done=false, terminated=false.clone(), truncated=false.clone())
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        r = self.task.step(tensordict.get("action"))
        out = self._pack(r.obs, r.info)
        out.update(
            reward=r.reward[:, None],
            terminated=r.terminated[:, None],
            truncated=r.truncated[:, None],
            done=(r.terminated | r.truncated)[:, None],
        )
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    def _set_seed(self, seed: int | None) -> None:
        if seed is not None:
            self.task.generator.manual_seed(int(seed))
