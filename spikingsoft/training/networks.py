"""The paper's policy: separate 2x64 MLP actor (TanhNormal over the action bounds) and critic, behind a running
observation normaliser whose statistics are part of the policy (saved in both modules' state_dicts)."""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import MLP, NormalParamExtractor, ProbabilisticActor, TanhNormal, ValueOperator


class RunningNorm(nn.Module):
    """Normalises observations (..., D) with running mean and variance (Chan et al. parallel update).

    Frozen during collection and the PPO epochs; `update` is called once per iteration, after the update, so the
    log-probabilities PPO compares were all computed with the same statistics.
    """

    def __init__(self, dim: int, clip: float = 10.0, eps: float = 1e-8):
        super().__init__()
        self.clip, self.eps = clip, eps
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("var", torch.ones(dim))
        self.register_buffer("count", torch.zeros((), dtype=torch.int64))  # integer: not cast by .to(dtype)

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        x = x.reshape(-1, x.shape[-1]).to(self.mean)
        x = x[torch.isfinite(x).all(-1)]
        n = x.shape[0]
        if n == 0:
            return
        m, v = x.mean(0), x.var(0, unbiased=False)
        old = int(self.count)
        total = old + n
        delta = m - self.mean
        w, w_old = n / total, old / total
        self.mean += delta * w
        self.var.copy_(self.var * w_old + v * w + delta**2 * (w * w_old))
        self.count.fill_(total)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = (x - self.mean.to(x)) / torch.sqrt(self.var.to(x) + self.eps)
        return x.clamp(-self.clip, self.clip)


def make_actor_critic(obs_dim: int, action_dim: int, low: float, high: float, hidden: list[int],
                      dtype: torch.dtype = torch.float32, device: str | torch.device = "cpu"):
    """(actor, critic, norm). actor: observation -> action, sample_log_prob; critic: observation -> state_value."""
    norm = RunningNorm(obs_dim).to(device=device, dtype=dtype)
    mlp = lambda out: MLP(in_features=obs_dim, out_features=out, num_cells=hidden, activation_class=nn.Tanh,
                          device=device).to(dtype)
    actor_net = nn.Sequential(
        norm, mlp(2 * action_dim), NormalParamExtractor(),
    )
    critic_net = nn.Sequential(
        norm, mlp(1),
    )
    actor = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=["observation"], out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"], out_keys=["action"], distribution_class=TanhNormal,
        distribution_kwargs={"low": low, "high": high}, return_log_prob=True,
    )
    critic = ValueOperator(critic_net, in_keys=["observation"])
    return actor, critic, norm
