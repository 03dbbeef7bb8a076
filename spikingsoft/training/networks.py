"""The paper's policy: separate 2x64 MLP actor (TanhNormal over the action bounds) and critic, behind a running
observation normaliser whose statistics are part of the policy (saved in both modules' state_dicts)."""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import MLP, NormalParamExtractor, ProbabilisticActor, TanhNormal, ValueOperator


OBS_NORMS = ("diag", "whiten")


class RunningNorm(nn.Module):
    """Normalises observations (..., D) with a running mean and (co)variance (Chan et al. parallel update).

    `diag`: each feature by its own std. `whiten`: ZCA whitening with the running covariance C, x -> W (x - mean)
    with W = U (Λ + ε·λ_max)^-1/2 Uᵀ, so correlated features get decorrelated. This matters for the snake's
    observation: the 2(N+1) target-minus-node coordinates move together (the target's offset, ~4 m), while the
    heading and the body's shape live in their small differences (~0.1 m); per-feature scaling leaves those
    differences tiny and ill-conditioned for the first layer, whitening gives them unit variance.

    Frozen during collection and the PPO epochs; `update` is called once per iteration, after the update, so the
    log-probabilities PPO compares were all computed with the same statistics.
    """

    def __init__(self, dim: int, clip: float = 10.0, eps: float = 1e-8, mode: str = "diag",
                 whiten_eps: float = 1e-6):
        super().__init__()
        if mode not in OBS_NORMS:
            raise ValueError(f"obs_norm={mode!r}; accepted: {', '.join(OBS_NORMS)}")
        self.clip, self.eps, self.mode, self.whiten_eps = clip, eps, mode, whiten_eps
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("var", torch.ones(dim))
        self.register_buffer("count", torch.zeros((), dtype=torch.int64))  # integer: not cast by .to(dtype)
        if mode == "whiten":
            self.register_buffer("cov", torch.eye(dim))
            self.register_buffer("W", torch.eye(dim))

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
        if self.mode == "whiten":
            xc = (x - m).double()
            c = xc.T @ xc / n
            d = delta.double()
            cov = self.cov.double() * w_old + c * w + torch.outer(d, d) * (w * w_old)
            self.cov.copy_(cov)
            lam, U = torch.linalg.eigh(cov)
            lam = lam.clamp(min=0.0) + self.whiten_eps * float(lam.max().clamp(min=1e-12)) + self.eps
            self.W.copy_((U * lam.rsqrt()) @ U.T)
        self.mean += delta * w
        self.var.copy_(self.var * w_old + v * w + delta**2 * (w * w_old))
        self.count.fill_(total)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.mode == "whiten":
            x = (x - self.mean.to(x)) @ self.W.to(x)  # W is symmetric
        else:
            x = (x - self.mean.to(x)) / torch.sqrt(self.var.to(x) + self.eps)
        return x.clamp(-self.clip, self.clip)


def make_actor_critic(obs_dim: int, action_dim: int, low: float, high: float, hidden: list[int],
                      dtype: torch.dtype = torch.float32, device: str | torch.device = "cpu", obs_norm: str = "diag"):
    """(actor, critic, norm). actor: observation -> action, sample_log_prob; critic: observation -> state_value."""
    norm = RunningNorm(obs_dim, mode=obs_norm).to(device=device, dtype=dtype)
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


def trained_actor(task, run_cfg: dict, actor_state: dict):
    """The actor a run's config describes (hidden sizes, normaliser) for `task`, with its saved weights, in eval
    mode: what evaluation and the shipped-policy loader play."""
    lo, hi = task.controller.action_bounds
    ppo = run_cfg.get("ppo", {})
    actor, _, _ = make_actor_critic(task.obs_dim, task.action_dim, lo, hi, list(ppo.get("hidden", [64, 64])),
                                    task.dtype, task.device, obs_norm=ppo.get("obs_norm", "diag"))
    actor.load_state_dict(actor_state)
    return actor.eval()
