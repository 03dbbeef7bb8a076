"""`ppo.obs_norm_update=step`: the observation statistics learn at every env step, as Stable-Baselines3's
VecNormalize counts them, the policy trains on the observations as normalised at collection, and the checkpoint
plays raw observations."""

from __future__ import annotations

import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from spikingsoft.training import checkpoint as ckpt_io
from spikingsoft.training.networks import trained_actor
from spikingsoft.training.ppo import Trainer
from spikingsoft.training.step_norm import NORM_KEY

from test_training import tiny_cfg


def step_cfg(**ppo):
    cfg = tiny_cfg()
    cfg["ppo"] = {**cfg["ppo"], "obs_norm_update": "step", "mirror": False, **ppo}
    return cfg


def test_statistics_count_one_observation_per_snake_and_step_as_vecnormalize(tmp_path):
    t = Trainer(step_cfg(), tmp_path)
    B, T = t.task.num_envs, 12  # 0.4 s episodes at 20 Hz: every snake times out after step 8, none at the last step
    with torch.no_grad():
        data = t.env.rollout(T, t.policy, break_when_any_done=False)
    done = data["next", "done"].squeeze(-1)
    assert done[:, 7].all() and not done[:, -1].any()
    # what VecNormalize adds up: the first observations, then each step's new one, the reset one where an episode
    # ended (the terminal observation is not counted)
    counted = [data["observation"][:, 0]]
    for s in range(T):
        counted.append(data["next", "observation"][:, s][~done[:, s]])
        counted.append(data["observation"][:, s + 1][done[:, s]] if s + 1 < T else data["observation"][:0, 0])
    counted = torch.cat(counted).double()
    assert int(t.norm.count) == counted.shape[0] == B * (T + 1)
    torch.testing.assert_close(t.norm.mean.double(), counted.mean(0), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(t.norm.var.double(), counted.var(0, unbiased=False), rtol=1e-4, atol=1e-5)
    # the first step's policy input: the first observations normalised by their own statistics, clipped at 10
    first = data["observation"][:, 0].double()
    expected = ((first - first.mean(0)) / torch.sqrt(first.var(0, unbiased=False) + 1e-8)).clamp(-10, 10)
    torch.testing.assert_close(data[NORM_KEY][:, 0].double(), expected, rtol=1e-4, atol=1e-4)
    # a later step's: normalised with the statistics of its time, not the final ones
    assert not torch.allclose(data[NORM_KEY][:, 3], t.norm(data["observation"][:, 3]))


def test_a_step_normalised_run_trains_resumes_and_plays_raw_observations(tmp_path):
    t = Trainer(step_cfg(total_frames=32), tmp_path)
    assert t.loss_keys[0] == NORM_KEY
    t.train(progress=False)
    ck = ckpt_io.load(tmp_path)
    assert ck["frames"] == 32 and ck["config"]["ppo"]["obs_norm_update"] == "step"
    count = int(t.norm.count)
    assert count == 4 * (1 + 32 // 4)  # 4 snakes: their first observations, then one per step
    # the shipped-policy loader rebuilds the full actor: on raw observations it acts as the trained one did on
    # the normalised ones
    actor = trained_actor(t.task, ck["config"], ck["actor"])
    obs = torch.randn(6, t.task.obs_dim) * 2 + 1
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        played = actor(observation=obs)
        trained = t.policy(**{NORM_KEY: t.norm(obs)})
    torch.testing.assert_close(played[0], trained[0])  # loc
    again = Trainer(ck["config"] | {"ppo": {**ck["config"]["ppo"], "total_frames": 48}}, tmp_path, resume=ck)
    assert int(again.norm.count) == count
    again.train(progress=False)
    assert ckpt_io.load(tmp_path)["frames"] == 48 and int(again.norm.count) == count + 4 * (1 + 16 // 4)
