"""LeanPPO's update against Stable-Baselines3's own `PPO.train` on the same rollout: identical to the bit."""

import numpy as np
import pytest
import torch

pytest.importorskip("stable_baselines3")

import gymnasium as gym  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.logger import configure  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

from spikingsoft.sb3.lean_ppo import LeanPPO  # noqa: E402

OBS, ACT, ENVS, STEPS = 23, 6, 4, 64   # the dts 3x3 observation and action sizes; a small rollout
LOGGED = ("train/entropy_loss", "train/policy_gradient_loss", "train/value_loss", "train/approx_kl",
          "train/clip_fraction", "train/loss", "train/explained_variance", "train/std", "train/n_updates")


class _Box(gym.Env):
    observation_space = gym.spaces.Box(-np.inf, np.inf, (OBS,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (ACT,), np.float32)

    def reset(self, seed=None, options=None):
        return np.zeros(OBS, np.float32), {}

    def step(self, action):
        return np.zeros(OBS, np.float32), 0.0, False, False, {}


def _model(cls, policy="MlpPolicy", **kw):
    """A PPO of `cls` (seed 0, the recipe's 2x64 tanh MlpPolicy) whose rollout buffer holds a fixed random rollout."""
    m = cls(policy, DummyVecEnv([_Box] * ENVS), n_steps=STEPS, batch_size=32, n_epochs=3, seed=0, device="cpu",
            policy_kwargs={"net_arch": {"pi": [64, 64], "vf": [64, 64]}, "activation_fn": torch.nn.Tanh}, **kw)
    m.set_logger(configure(None, []))
    rb, rng = m.rollout_buffer, np.random.default_rng(1)
    for name in ("observations", "actions", "values", "advantages", "returns"):
        rb.__dict__[name][:] = rng.standard_normal(rb.__dict__[name].shape)
    with torch.no_grad():  # old log-probs near the current policy's, so that some ratios clip and some do not
        _, lp, _ = m.policy.evaluate_actions(torch.as_tensor(rb.observations.reshape(-1, OBS)),
                                             torch.as_tensor(rb.actions.reshape(-1, ACT)))
    rb.log_probs[:] = lp.numpy().reshape(rb.log_probs.shape) + 0.3 * rng.standard_normal(rb.log_probs.shape)
    rb.full, rb.generator_ready = True, False
    m._current_progress_remaining = 0.7
    return m


def _train(m):
    np.random.seed(123)
    m.train()
    return m, np.random.rand()  # the numpy stream after the update: the minibatch draws must be SB3's


@pytest.mark.parametrize("kw", [{}, {"target_kl": 0.02}, {"ent_coef": 0.01, "normalize_advantage": False}],
                         ids=["recipe", "target_kl_stops_early", "entropy_bonus"])
def test_lean_update_is_sb3s_to_the_bit(kw):
    (sb3, after_sb3), (lean, after_lean) = _train(_model(PPO, **kw)), _train(_model(LeanPPO, **kw))
    assert lean._lean()
    moved, start = 0.0, _model(PPO, **kw).policy.state_dict()
    for (name, a), (_, b) in zip(sb3.policy.state_dict().items(), lean.policy.state_dict().items()):
        assert torch.equal(a, b), name
        moved = max(moved, float((a - start[name]).abs().max()))
    assert moved > 1e-4  # the update did change the weights
    for key in LOGGED:
        assert sb3.logger.name_to_value[key] == lean.logger.name_to_value[key], key
    assert after_sb3 == after_lean
    if "target_kl" in kw:
        assert sb3._n_updates < 3  # the early stop was exercised


def _halve_first_layer(module, args, out):
    return out / 2


@pytest.mark.parametrize("setting", ["gsde", "forward_hook", "policy_subclass"])
def test_uncovered_settings_fall_back_to_sb3s_train(setting):
    """What the lean path does not reproduce (gSDE; a hook or an override it would skip) runs SB3's train()."""
    from stable_baselines3.common.policies import ActorCriticPolicy

    class Policy(ActorCriticPolicy):
        def evaluate_actions(self, obs, actions):
            values, log_prob, entropy = super().evaluate_actions(obs, actions)
            return 2 * values, log_prob, entropy

    def model(cls):
        if setting == "gsde":
            return _model(cls, use_sde=True)
        m = _model(cls, policy=Policy) if setting == "policy_subclass" else _model(cls)
        if setting == "forward_hook":
            m.policy.mlp_extractor.policy_net[0].register_forward_hook(_halve_first_layer)
        return m

    lean = model(LeanPPO)
    assert not lean._lean()
    (sb3, _), (lean, _) = _train(model(PPO)), _train(lean)
    for (name, a), (_, b) in zip(sb3.policy.state_dict().items(), lean.policy.state_dict().items()):
        assert torch.equal(a, b), name


def test_lean_and_sb3_checkpoints_load_into_each_other(tmp_path):
    lean, _ = _train(_model(LeanPPO))
    lean.save(tmp_path / "m.zip")
    back = PPO.load(tmp_path / "m.zip", device="cpu")
    for (name, a), (_, b) in zip(lean.policy.state_dict().items(), back.policy.state_dict().items()):
        assert torch.equal(a, b), name
    assert isinstance(LeanPPO.load(tmp_path / "m.zip", device="cpu"), LeanPPO)


def test_the_default_trainer_trains_as_sb3s_ppo_would(tmp_path, monkeypatch):
    """Two iterations of the snake trainer (collection, VecNormalize, update): the same weights with SB3's train()."""
    from test_sb3_trainer import tiny_cfg

    from spikingsoft.training.run import make_trainer

    def weights(folder):
        t = make_trainer(tiny_cfg(total=24, minibatch_size=4), folder)
        assert isinstance(t.model, LeanPPO)
        t.train(progress=False)
        return t.model.policy.state_dict()

    lean = weights(tmp_path / "lean")
    monkeypatch.setattr(LeanPPO, "train", PPO.train)
    sb3 = weights(tmp_path / "sb3")
    for name, a in lean.items():
        assert torch.equal(a, sb3[name]), name
