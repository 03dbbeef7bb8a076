"""A Stable-Baselines3 PPO policy exported into a SpikingSoft checkpoint, playable without SB3.

`export_checkpoint(model, vecnormalize, cfg, path)` writes a `checkpoint.pt` that `evaluate.py checkpoint=...`,
`spikingsoft.pretrained.load_policy` and the recorder accept like a train.py checkpoint; its `policy_format` is
"sb3" and its `actor` holds the weights of `SB3Actor`: SB3's deterministic action for an `MlpPolicy` with a
diagonal Gaussian (the mean, clipped to the action box), behind VecNormalize's observation normalisation. A
policy trained with gSDE (`ppo.use_sde`) exports its mean the same way; its noise is not exported (no sampled play).
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import Tensor, nn

FORMAT = "sb3"


class SB3Actor(nn.Module):
    """obs (B, obs_dim) -> clip((obs - mean) / sqrt(var + eps), ±clip_obs) -> MLP (tanh or relu) -> clamp(lo, hi).

    Shapes follow SB3's MlpPolicy: `hidden` Linear layers (mlp_extractor.policy_net) then the action_net Linear.
    """

    def __init__(self, obs_dim: int, action_dim: int, hidden: list[int], activation: str = "tanh"):
        super().__init__()
        act = {"tanh": nn.Tanh, "relu": nn.ReLU}[activation]
        layers, d = [], obs_dim
        for h in hidden:
            layers += [nn.Linear(d, h), act()]
            d = h
        self.body = nn.Sequential(*layers)
        self.action_net = nn.Linear(d, action_dim)
        for name, size in (("obs_mean", obs_dim), ("obs_var", obs_dim), ("low", action_dim), ("high", action_dim)):
            self.register_buffer(name, torch.zeros(size))
        self.register_buffer("log_std", torch.zeros(action_dim))  # the Gaussian's state-independent log std
        self.register_buffer("obs_var_eps", torch.tensor(1e-8))
        self.register_buffer("clip_obs", torch.tensor(float("inf")))

    def forward(self, obs: Tensor, sample: bool = False) -> Tensor:
        z = (obs - self.obs_mean) / torch.sqrt(self.obs_var + self.obs_var_eps)
        z = z.clamp(-self.clip_obs, self.clip_obs)
        a = self.action_net(self.body(z))
        if sample:  # SB3's DiagGaussianDistribution, then the clip to the box its collection applies
            a = a + self.log_std.exp() * torch.randn_like(a)
        return torch.maximum(torch.minimum(a, self.high), self.low)


def actor_from_state(task, cfg: dict, state: dict) -> SB3Actor:
    """The exported actor for `task`, in the task's dtype and device, in eval mode (`cfg["sb3"]`: its layout)."""
    a = cfg["sb3"]
    actor = SB3Actor(task.obs_dim, task.action_dim, list(a["hidden"]), a["activation"])
    state = dict(state)
    if "log_std" not in state:  # exported before the log std was kept: deterministic play only
        state["log_std"] = torch.full((task.action_dim,), float("nan"))
    actor.load_state_dict(state)
    actor.exploration = a.get("exploration", "gaussian")
    return actor.to(dtype=task.dtype, device=task.device).eval()


def policy(actor: SB3Actor, sample: bool = False):
    """`act(obs) -> action` (torch, no grad) of an exported actor: its clipped mean, or a clipped sample."""
    if sample and not bool(torch.isfinite(actor.log_std).all()):  # no per-action std was exported
        from ..errors import ConfigError

        if getattr(actor, "exploration", "gaussian") == "gsde":
            raise ConfigError("this SB3 checkpoint explored with gSDE (ppo.use_sde=true), whose state-dependent noise "
                              "is not exported, so it cannot be sampled; use policy=trained.")
        raise ConfigError("this exported SB3 checkpoint has no log std (exported by an older version), so it cannot "
                          "be sampled; re-export it with spikingsoft.sb3.policy.export_checkpoint or use "
                          "policy=trained.")
    def act(obs: Tensor) -> Tensor:
        with torch.no_grad():
            return actor(obs, sample)

    return act


def export_checkpoint(model, vecnormalize, cfg: dict, path: str | Path, frames: int,
                      extra: dict | None = None) -> Path:
    """Write SB3 `model` (PPO with MlpPolicy) and its VecNormalize (or None) as a SpikingSoft checkpoint.

    cfg: the run's config (controller, snake, env, seed ... as train.py stores it; for a `SnakeVecEnv`,
    `gym_env.task_config` with the env's arguments); frames: env steps trained; extra: more keys for the checkpoint
    (the `ppo=sb3` trainer's iteration, trainer name and RNG states). Where `vecnormalize` wraps a SnakeVecEnv, a
    cfg whose snake is not the env's is refused: evaluate.py would rebuild the wrong body.
    """
    from ..config import snake_config
    from ..errors import ConfigError
    from ..training import checkpoint as ckpt_io

    task = getattr(getattr(vecnormalize, "unwrapped", None), "task", None)
    c = snake_config(cfg)
    if task is not None and c != task.snake.cfg:
        e = task.snake.cfg
        other = "" if c.length != e.length else ", other constants"
        raise ConfigError(
            f"cfg's snake ({c.segments}x{c.nodes}, L = {c.length:g} m{other}) is not the env's ({e.segments}x"
            f"{e.nodes}, L = {e.length:g} m); export with the env's own config, "
            "spikingsoft.gym_env.task_config(num_envs, controller, snake, ...).")

    pol = model.policy
    linears = [m for m in pol.mlp_extractor.policy_net if isinstance(m, nn.Linear)]
    acts = {type(m).__name__ for m in pol.mlp_extractor.policy_net if not isinstance(m, nn.Linear)}
    activation = {"Tanh": "tanh", "ReLU": "relu"}[acts.pop()] if acts else "tanh"
    hidden = [m.out_features for m in linears]
    obs_dim, action_dim = linears[0].in_features, pol.action_net.out_features
    actor = SB3Actor(obs_dim, action_dim, hidden, activation)
    with torch.no_grad():
        for mine, theirs in zip([m for m in actor.body if isinstance(m, nn.Linear)], linears):
            mine.load_state_dict(theirs.state_dict())
        actor.action_net.load_state_dict(pol.action_net.state_dict())
        gsde = bool(getattr(pol, "use_sde", False))
        if gsde:  # a (features, actions) noise-scale matrix, not one std per action: sampled play is refused
            actor.log_std.fill_(float("nan"))
        else:
            actor.log_std.copy_(pol.log_std.detach())
        space = model.action_space
        actor.low.copy_(torch.as_tensor(space.low))
        actor.high.copy_(torch.as_tensor(space.high))
        if vecnormalize is not None and vecnormalize.norm_obs:
            actor.obs_mean.copy_(torch.as_tensor(vecnormalize.obs_rms.mean))
            actor.obs_var.copy_(torch.as_tensor(vecnormalize.obs_rms.var))
            actor.obs_var_eps.fill_(vecnormalize.epsilon)
            actor.clip_obs.fill_(vecnormalize.clip_obs)
        else:
            actor.obs_var.fill_(1.0)
            actor.obs_var_eps.fill_(0.0)
    cfg = {**cfg, "sb3": {"hidden": hidden, "activation": activation, "exploration": "gsde" if gsde else "gaussian"}}
    state = {"identity": ckpt_io.identity(cfg), "config": cfg, "actor": actor.state_dict(),
             "policy_format": FORMAT, "frames": int(frames), **(extra or {})}
    return ckpt_io.save_atomic(state, Path(path))
