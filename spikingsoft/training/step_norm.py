"""Observation statistics updated at every env step, as Stable-Baselines3's VecNormalize does (`ppo.obs_norm_update=step`).

`StepObsNorm` is a TorchRL transform on the training env. At every step it adds the snakes' new observations to
the policy's `RunningNorm` and writes them normalised under `observation_norm`; at a reset it adds the reset
snakes' first observations. Each snake so contributes one observation per step, its reset one where an episode
ended, exactly what VecNormalize counts (the terminal observation of an ending episode is normalised but not
counted). The policy acts on, and PPO later scores, the normalised observation as it was at collection, so the
statistics may move within a rollout without the stored log-probabilities going stale.

`prenormalised` gives the actor and critic that read `observation_norm`: the same MLPs and log std, without the
normaliser in front. The trainer collects, computes GAE and trains with those; the checkpoint keeps the full
actor and critic (normaliser included, its statistics those the transform accumulated), so evaluation plays raw
observations as for the per-rollout recipe.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.envs.transforms import Transform
from torchrl.modules import ProbabilisticActor, ValueOperator

from .networks import RunningNorm

NORM_KEY = "observation_norm"
"""Where the normalised observation lives in the training data."""


class StepObsNorm(Transform):
    """Update `norm` with each step's observations, then write them normalised to `NORM_KEY` (module docstring)."""

    def __init__(self, norm: RunningNorm, in_key: str = "observation", out_key: str = NORM_KEY):
        super().__init__(in_keys=[in_key], out_keys=[out_key])
        self.norm = norm

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        obs = next_tensordict.get(self.in_keys[0])
        done = next_tensordict.get("done", None)
        going_on = obs if done is None else obs[~done.reshape(obs.shape[:-1])]
        self.norm.update(going_on)  # an ending episode's snake is counted by its reset observation instead
        next_tensordict.set(self.out_keys[0], self.norm(obs))
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        obs = tensordict_reset.get(self.in_keys[0])
        mask = None if tensordict is None else tensordict.get("_reset", None)
        self.norm.update(obs if mask is None else obs[mask.reshape(obs.shape[:-1])])
        tensordict_reset.set(self.out_keys[0], self.norm(obs))
        return tensordict_reset

    def transform_observation_spec(self, observation_spec):
        observation_spec[self.out_keys[0]] = observation_spec[self.in_keys[0]].clone()
        return observation_spec


def prenormalised(actor: ProbabilisticActor, critic: ValueOperator, key: str = NORM_KEY):
    """(actor, critic) reading `key`: the modules of `networks.make_actor_critic`'s actor and critic (which share
    their parameters with these) without the `RunningNorm` in front of them."""
    actor_net, critic_net = actor.module[0].module, critic.module
    for net in (actor_net, critic_net):
        if not (isinstance(net, nn.Sequential) and isinstance(net[0], RunningNorm)):
            raise ValueError("prenormalised needs make_actor_critic's modules (a RunningNorm first)")
    inner = actor.module[0]
    train_actor = ProbabilisticActor(
        TensorDictModule(nn.Sequential(*actor_net[1:]), in_keys=[key], out_keys=list(inner.out_keys)),
        in_keys=list(actor.module[1].in_keys),
        out_keys=["action"], distribution_class=actor.module[1].distribution_class,
        distribution_kwargs=actor.module[1].distribution_kwargs, return_log_prob=True,
    )
    train_critic = ValueOperator(nn.Sequential(*critic_net[1:]), in_keys=[key])
    return train_actor, train_critic
