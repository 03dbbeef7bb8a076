"""The paper's policy: separate 2x64 MLP actor and critic behind a running observation normaliser whose statistics
are part of the policy (saved in both modules' state_dicts).

Two action distributions (`ppo.distribution`):
- `gaussian` (the default recipe): a diagonal Gaussian whose mean is the MLP's output and whose log std is one
  learned parameter per action dimension, independent of the state (tensordict's AddStateIndependentNormalScale),
  as Stable-Baselines3's MlpPolicy. Samples are not squashed: the controller clips them to its action box, and PPO
  scores the unclipped sample. The deterministic action is the mean (clipped by the controller).
- `tanh_normal`: a TanhNormal squashed into the action bounds, its scale an MLP output (recipes before 2026-12-17).

`mirror`: the actor's mean and the critic are made mirror-symmetric by construction (`Mirrored`): each evaluates its
MLP on the observation and on its mirror image and averages, so the policy turns left exactly as it turns right and
the value of a state is its mirror image's (the task's reflection y -> -y, `TargetReaching.mirror`).

`init="orthogonal"` initialises every Linear layer orthogonally with zero bias, gains √2 for hidden layers, 0.01
for the policy head and 1 for the value head (SB3's and CleanRL's PPO initialisation).
"""

from __future__ import annotations

import torch
from tensordict.nn import AddStateIndependentNormalScale, TensorDictModule
from torch import nn
from torchrl.modules import MLP, IndependentNormal, NormalParamExtractor, ProbabilisticActor, TanhNormal, ValueOperator

from .saved_runs import saved_recipe


OBS_NORMS = ("diag", "whiten")
DISTRIBUTIONS = ("gaussian", "tanh_normal")
INITS = ("orthogonal", "default")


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


class Mirrored(nn.Module):
    """net made equivariant under a sign flip of its inputs and outputs: x -> (net(x) + out_sign ⊙ net(in_sign ⊙ x))
    / 2, so that f(in_sign ⊙ x) = out_sign ⊙ f(x) for signs ±1, to round-off: exactly where the matrix products
    round each row alike whatever its place in the batch (not always: an AVX2 CPU's GEMM rounds the rows of a
    batch of 7 by 1 ulp apart). x (..., D_in) -> (..., D_out)."""

    def __init__(self, net: nn.Module, in_sign: list[float], out_sign: list[float]):
        super().__init__()
        self.net = net
        self.register_buffer("in_sign", torch.tensor(in_sign), persistent=False)
        self.register_buffer("out_sign", torch.tensor(out_sign), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        both = self.net(torch.stack((x, x * self.in_sign.to(x))))  # one pass over the pair
        return 0.5 * (both[0] + both[1] * self.out_sign.to(both))


def mirror_signs(task, wanted: bool) -> tuple[list[float], list[float]] | None:
    """The mirror an actor for `task` is built with when ppo.mirror is `wanted`: the task's signs
    (`TargetReaching.mirror`), or None when not wanted or the task has no mirror symmetry (e.g. the cpg controller)."""
    return task.mirror() if wanted else None


def make_actor_critic(obs_dim: int, action_dim: int, low: float, high: float, hidden: list[int],
                      dtype: torch.dtype = torch.float32, device: str | torch.device = "cpu", obs_norm: str = "diag",
                      distribution: str = "gaussian", init: str = "orthogonal", log_std_init: float = 0.0,
                      mirror: tuple[list[float], list[float]] | None = None):
    """(actor, critic, norm). actor: observation (B, obs_dim) -> action (B, action_dim), action_log_prob (B,);
    critic: observation -> state_value (B, 1). Arguments after `device`: module docstring (the defaults are the
    default recipe's); mirror: (observation signs, action signs) of the task's symmetry (`TargetReaching.mirror`;
    tanh_normal: the mean mirrored, the scale averaged over both images, the bounds symmetric)."""
    if distribution not in DISTRIBUTIONS:
        raise ValueError(f"distribution={distribution!r}; accepted: {', '.join(DISTRIBUTIONS)}")
    if mirror is not None and low != -high:
        raise ValueError(f"a mirrored actor needs symmetric action bounds, got [{low}, {high}]")
    norm = RunningNorm(obs_dim, mode=obs_norm).to(device=device, dtype=dtype)
    mlp = lambda out: MLP(in_features=obs_dim, out_features=out, num_cells=hidden, activation_class=nn.Tanh,
                          device=device).to(dtype)
    # the normaliser sits inside the mirror: each image is normalised with the same statistics; without a mirror
    # the layers stay where checkpoints have them (norm, mlp[, head] in one Sequential)
    def sym(out_sign: list[float], *layers: nn.Module) -> list[nn.Module]:
        return [Mirrored(nn.Sequential(*layers), mirror[0], out_sign).to(device)] if mirror else list(layers)

    act_sign = list(mirror[1]) if mirror else []
    if distribution == "gaussian":
        policy_mlp = mlp(action_dim)
        head = AddStateIndependentNormalScale(action_dim, scale_mapping="exp", scale_lb=1e-8,
                                              init_value=float(log_std_init), device=device).to(dtype)
        actor_net = nn.Sequential(*sym(act_sign, norm, policy_mlp), head)
        dist_class, dist_kwargs = IndependentNormal, {}
    else:
        policy_mlp = mlp(2 * action_dim)
        # (loc, scale) halves: the scale is even
        actor_net = nn.Sequential(*sym(act_sign + [1.0] * action_dim, norm, policy_mlp), NormalParamExtractor())
        dist_class, dist_kwargs = TanhNormal, {"low": low, "high": high}
    value_mlp = mlp(1)
    critic_net = nn.Sequential(*sym([1.0], norm, value_mlp))
    if init == "orthogonal":
        orthogonal_init(policy_mlp, head_gain=0.01)
        orthogonal_init(value_mlp, head_gain=1.0)
    elif init != "default":
        raise ValueError(f"init={init!r}; accepted: {', '.join(INITS)}")
    actor = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=["observation"], out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"], out_keys=["action"], distribution_class=dist_class,
        distribution_kwargs=dist_kwargs, return_log_prob=True,
    )
    critic = ValueOperator(critic_net, in_keys=["observation"])
    return actor, critic, norm


@torch.no_grad()
def orthogonal_init(net: nn.Module, head_gain: float, hidden_gain: float = 2.0**0.5) -> None:
    """Orthogonal weights and zero biases for every Linear layer of `net`: `hidden_gain` for all but the last,
    `head_gain` for the last."""
    linears = [m for m in net.modules() if isinstance(m, nn.Linear)]
    for i, layer in enumerate(linears):
        nn.init.orthogonal_(layer.weight, gain=head_gain if i == len(linears) - 1 else hidden_gain)
        nn.init.zeros_(layer.bias)


def trained_actor(task, run_cfg: dict, actor_state: dict):
    """The actor a run's config describes (hidden sizes, normaliser) for `task`, with its saved weights, in eval
    mode: what evaluation and the shipped-policy loader play."""
    lo, hi = task.controller.action_bounds
    ppo = saved_recipe(run_cfg.get("ppo", {}))  # a run's config lacks what did not exist yet
    actor, _, _ = make_actor_critic(task.obs_dim, task.action_dim, lo, hi, list(ppo.get("hidden", [64, 64])),
                                    task.dtype, task.device, obs_norm=ppo.get("obs_norm", "diag"),
                                    distribution=ppo["distribution"],
                                    mirror=mirror_signs(task, ppo.get("mirror", False)))
    actor.load_state_dict(actor_state)
    return actor.eval()
