"""SB3's PPO with a leaner update: the same minibatches, losses and optimiser steps, less Python per minibatch.

The `ppo=sb3` baseline (`conf/ppo/sb3.yaml`) makes 1,280 gradient steps per 8,192-frame rollout (10 epochs x 128
minibatches of 64), and on one CPU thread SB3's `PPO.train` spends about as long on them as the snakes take to
simulate the rollout: most of it is per-minibatch overhead (a `torch.distributions.Normal` built and validated,
numpy-to-torch copies of every minibatch, module hooks, Adam's per-tensor loop), not arithmetic on a 2x64 MLP.
`LeanPPO.train` computes the same update with that overhead removed:

- the rollout is turned into torch tensors once per update; each minibatch indexes them with the same
  `np.random.permutation` draw per epoch that SB3's `RolloutBuffer.get` makes (so the numpy RNG stream, and hence
  a resumed run's, is unchanged);
- the diagonal Gaussian's log-probability and entropy are written out as `torch.distributions.Normal` computes
  them (log_prob = -(a - mu)^2 / (2 sigma^2) - log sigma - log sqrt(2 pi), summed over action dimensions);
- Adam runs its multi-tensor (`foreach`) implementation (on the CPU the same per-tensor operations, with less
  Python between them; the flag stays in the optimiser's param groups and so in `sb3_model.zip`, harmlessly), and
  gradient clipping gets a fixed parameter list.

Every loss, the clip-fraction, approx-KL and the logged values are SB3's own formulas, and an update's weights are
SB3's `PPO.train`'s on the same rollout to the bit (`tests/test_sb3_update.py`). The bitwise identity depends on
the order of the operations in `_evaluate`, which follow SB3's and torch's: change them only with that test run.
Only what `_lean()` accepts takes this path: `MlpPolicy`'s own classes (no overridden policy, extractor, buffer or
module hooks), a Box observation and a Box action space with the diagonal Gaussian, no gSDE, no clipped value
function, Adam. Anything else runs SB3's `train()` unchanged. Checkpoints are SB3's: `LeanPPO.load` reads a
`PPO.save` zip and the other way round.
"""

from __future__ import annotations

import math

import numpy as np
import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.preprocessing import preprocess_obs
from stable_baselines3.common.torch_layers import FlattenExtractor, MlpExtractor
from stable_baselines3.common.utils import explained_variance

LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))
"""The constant `torch.distributions.Normal.log_prob` subtracts, written as it writes it."""
ENTROPY_0 = 0.5 + 0.5 * math.log(2 * math.pi)
"""A unit Gaussian's entropy, written as `torch.distributions.Normal.entropy` writes it."""


def _forward(module: th.nn.Module, x: th.Tensor) -> th.Tensor:
    """`module(x)` for a layer or an `nn.Sequential` of layers, without nn.Module's hook dispatch per layer."""
    layers = module if isinstance(module, th.nn.Sequential) else (module,)
    for layer in layers:
        x = layer.forward(x)
    return x


def _hooked(module: th.nn.Module) -> bool:
    """Whether any forward hook (on a submodule, or global) would run in `module(x)`: `_forward` skips them."""
    from torch.nn.modules import module as mod

    globals_ = (mod._global_forward_hooks, mod._global_forward_pre_hooks)
    return any(globals_) or any(m._forward_hooks or m._forward_pre_hooks for m in module.modules())


class LeanPPO(PPO):
    """`stable_baselines3.PPO` whose `train()` is the same update with less per-minibatch overhead (module doc)."""

    def _lean(self) -> bool:
        """Whether this model's update is one `train()` below reproduces (else SB3's own runs)."""
        p = self.policy
        return (type(p) is ActorCriticPolicy and type(p.mlp_extractor) is MlpExtractor
                and type(p.features_extractor) is FlattenExtractor and p.share_features_extractor
                and type(p.action_dist) is DiagGaussianDistribution and type(self.rollout_buffer) is RolloutBuffer
                and isinstance(self.action_space, spaces.Box) and isinstance(self.observation_space, spaces.Box)
                and not self.use_sde and self.clip_range_vf is None and type(p.optimizer) is th.optim.Adam
                and not any(g.get("differentiable") for g in p.optimizer.param_groups) and not _hooked(p))

    def _evaluate(self, obs: th.Tensor, actions: th.Tensor):
        """(values (B,), log_prob (B,), entropy (B,)) as `ActorCriticPolicy.evaluate_actions` returns them."""
        p = self.policy
        features = p.features_extractor.forward(preprocess_obs(obs, p.observation_space, p.normalize_images))
        mean = _forward(p.action_net, _forward(p.mlp_extractor.policy_net, features))
        values = _forward(p.value_net, _forward(p.mlp_extractor.value_net, features))
        std = th.ones_like(mean) * p.log_std.exp()  # DiagGaussianDistribution.proba_distribution
        if bool(th.isnan(mean).any()) or not bool((std > 0).all()):  # what Normal's argument check refuses
            raise ValueError("LeanPPO: the policy's action mean is NaN or its std is not positive (as "
                             "torch.distributions.Normal would refuse them)")
        log_prob = (-((actions - mean) ** 2) / (2 * std**2) - std.log() - LOG_SQRT_2PI).sum(dim=1)
        entropy = (ENTROPY_0 + th.log(std)).sum(dim=1)  # its own log, as Normal.entropy's: gradients sum as SB3's
        return values.flatten(), log_prob, entropy

    def train(self) -> None:
        if not self._lean():
            return super().train()
        policy = self.policy
        policy.set_training_mode(True)
        self._update_learning_rate(policy.optimizer)
        for group in policy.optimizer.param_groups:  # same Adam, multi-tensor kernels (unless asked otherwise)
            if group.get("foreach") is None:
                group["foreach"] = True
        params = list(policy.parameters())
        clip_range = self.clip_range(self._current_progress_remaining)  # type: ignore[operator]

        rb = self.rollout_buffer
        assert rb.full, ""
        if not rb.generator_ready:  # RolloutBuffer.get's flattening to (n_steps * n_envs, ...), done once
            for name in ("observations", "actions", "values", "log_probs", "advantages", "returns"):
                rb.__dict__[name] = rb.swap_and_flatten(rb.__dict__[name])
            rb.generator_ready = True
        n = rb.buffer_size * rb.n_envs
        data = [th.as_tensor(rb.observations, device=self.device),
                th.as_tensor(rb.actions.astype(np.float32, copy=False), device=self.device)]
        data += [th.as_tensor(rb.__dict__[k].reshape(n), device=self.device)
                 for k in ("log_probs", "advantages", "returns")]  # old values: unused without clip_range_vf

        entropy_losses, pg_losses, value_losses, clip_fractions = [], [], [], []
        continue_training = True
        for epoch in range(self.n_epochs):
            approx_kl_divs = []
            idx_all = th.as_tensor(np.random.permutation(n), device=self.device)  # RolloutBuffer.get's draw
            for start in range(0, n, self.batch_size):
                idx = idx_all[start:start + self.batch_size]
                obs, actions, old_log_prob, advantages, returns = (t[idx] for t in data)
                values, log_prob, entropy = self._evaluate(obs, actions)
                if self.normalize_advantage and len(advantages) > 1:
                    advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
                ratio = th.exp(log_prob - old_log_prob)
                policy_loss_1 = advantages * ratio
                policy_loss_2 = advantages * th.clamp(ratio, 1 - clip_range, 1 + clip_range)
                policy_loss = -th.min(policy_loss_1, policy_loss_2).mean()
                pg_losses.append(policy_loss.item())
                clip_fractions.append(th.mean((th.abs(ratio - 1) > clip_range).float()).item())
                value_loss = F.mse_loss(returns, values)
                value_losses.append(value_loss.item())
                entropy_loss = -th.mean(entropy)
                entropy_losses.append(entropy_loss.item())
                loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
                with th.no_grad():
                    log_ratio = log_prob - old_log_prob
                    approx_kl_div = th.mean((th.exp(log_ratio) - 1) - log_ratio).cpu().numpy()
                    approx_kl_divs.append(approx_kl_div)
                if self.target_kl is not None and approx_kl_div > 1.5 * self.target_kl:
                    continue_training = False
                    if self.verbose >= 1:
                        print(f"Early stopping at step {epoch} due to reaching max kl: {approx_kl_div:.2f}")
                    break
                policy.optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(params, self.max_grad_norm)
                policy.optimizer.step()
            self._n_updates += 1
            if not continue_training:
                break

        explained_var = explained_variance(rb.values.flatten(), rb.returns.flatten())
        self.logger.record("train/entropy_loss", np.mean(entropy_losses))
        self.logger.record("train/policy_gradient_loss", np.mean(pg_losses))
        self.logger.record("train/value_loss", np.mean(value_losses))
        self.logger.record("train/approx_kl", np.mean(approx_kl_divs))
        self.logger.record("train/clip_fraction", np.mean(clip_fractions))
        self.logger.record("train/loss", loss.item())
        self.logger.record("train/explained_variance", explained_var)
        self.logger.record("train/std", th.exp(policy.log_std).mean().item())
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/clip_range", clip_range)
