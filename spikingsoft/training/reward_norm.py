"""Rewards divided by the running standard deviation of the discounted return (`ppo.reward_norm: return`).

Each snake carries its discounted return R ← γ·R + r, reset to 0 when its episode ends; the variance of every R
seen so far is kept by a running (Chan et al.) update, and PPO learns from r / sqrt(var + eps), clipped to ±clip.
This is Stable-Baselines3's `VecNormalize(norm_reward=True)` and Gymnasium's `NormalizeReward`: the scale follows
the returns the policy actually earns, from the first crawl (rewards of −l², tens per episode) to a policy that
touches targets and rarely falls apart (−5000 on destruction), where a fixed scale fits only one stage.

Applied to a whole rollout at once: by default the returns of all its steps update the statistics, then its
rewards are scaled, so one rollout's rewards share one scale; `per_step=True` updates the statistics with each
step's returns before scaling that step's rewards, as SB3 does (`ppo.reward_norm_update=step`). The statistics
after a rollout are the same either way.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn


class ReturnNorm(nn.Module):
    """Running variance of the per-snake discounted return; `forward(reward, done)` scales a rollout's rewards.

    Buffers (saved with the checkpoint, so a resumed run keeps its scale):
    `returns` (B,): each snake's discounted return so far; `mean`, `var` (): its running moments; `count` ().
    """

    def __init__(self, num_envs: int, gamma: float, clip: float = 10.0, eps: float = 1e-8):
        super().__init__()
        self.gamma, self.clip, self.eps = float(gamma), float(clip), float(eps)
        self.register_buffer("returns", torch.zeros(num_envs, dtype=torch.float64))
        self.register_buffer("mean", torch.zeros((), dtype=torch.float64))
        self.register_buffer("var", torch.ones((), dtype=torch.float64))
        self.register_buffer("count", torch.tensor(1e-4, dtype=torch.float64))  # SB3's RunningMeanStd start

    @torch.no_grad()
    def forward(self, reward: Tensor, done: Tensor, per_step: bool = False) -> Tensor:
        """reward, done: (B, T) in time order along dim 1 (done: the episode ended at that step). Returns the
        scaled rewards (B, T), in reward's dtype, and advances the per-snake returns past the rollout.
        `per_step`: step t's rewards are scaled by the statistics of the returns up to step t (module docstring)."""
        r = reward.to(torch.float64)
        done = done.to(torch.bool)
        returns = torch.empty_like(r)
        scale = torch.empty_like(r[0]) if per_step else None  # (T,): each step's divisor
        ret = self.returns.clone()
        for t in range(r.shape[1]):
            ret = ret * self.gamma + r[:, t]
            returns[:, t] = ret
            if per_step:
                self._update(ret)
                scale[t] = torch.sqrt(self.var + self.eps)
            ret = torch.where(done[:, t], torch.zeros_like(ret), ret)
        self.returns.copy_(ret)
        if not per_step:
            self._update(returns.reshape(-1))
            scale = torch.sqrt(self.var + self.eps)
        scaled = r / scale
        return scaled.clamp(-self.clip, self.clip).to(reward.dtype)

    def _update(self, x: Tensor) -> None:
        n = x.numel()
        m, v = x.mean(), x.var(unbiased=False)
        total = self.count + n
        delta = m - self.mean
        self.mean += delta * n / total
        self.var.copy_((self.var * self.count + v * n + delta**2 * self.count * n / total) / total)
        self.count.copy_(total)

    @property
    def scale(self) -> float:
        """The divisor now applied to rewards."""
        return float(torch.sqrt(self.var + self.eps))
