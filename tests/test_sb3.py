"""The Stable-Baselines3 VecEnv over the batched task, and SB3 policies exported to our checkpoint format."""

import numpy as np
import pytest
import torch

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize  # noqa: E402

from snake_shapes import straight  # noqa: E402
from spikingsoft.config import build_task  # noqa: E402
from spikingsoft.evaluation import checkpoint_policy, evaluation_targets, run_episodes  # noqa: E402
from spikingsoft.gym_env import task_config  # noqa: E402
from spikingsoft.sb3 import SnakeVecEnv  # noqa: E402
from spikingsoft.sb3.policy import export_checkpoint  # noqa: E402
from spikingsoft.training import checkpoint as ckpt_io  # noqa: E402

SHORT = {"control_hz": 20.0, "time_limit": 0.15}  # 3 steps of 50 substeps


def test_step_contract_on_time_limit_and_touch():
    env = SnakeVecEnv(3, controller="torque", env_params=SHORT)
    obs = env.reset()
    assert obs.shape == (3, 20) and obs.dtype == np.float32 and straight(obs)
    act = np.full((3, 3), 0.1, dtype=np.float32)
    for k in range(3):
        obs, rew, dones, infos = env.step(act)
        assert rew.shape == (3,) and dones.dtype == bool and len(infos) == 3
        assert dones.all() == (k == 2)
    for info in infos:
        assert info["TimeLimit.truncated"] is True and not straight(info["terminal_observation"])
        assert set(info) >= {"head_distance", "silence", "reached", "destroyed", "game_time"}
    assert straight(obs)  # already the next episode's
    # a target under the head is touched within the first step: terminated, not truncated
    head = torch.tensor([[0.0, 0.0, 0.0], [0.1, 0.1, 0.1]], dtype=env.task.dtype)
    env.task.reset(targets=head)
    obs, rew, dones, infos = env.step(act)
    assert dones.all() and all(i["reached"] and i["TimeLimit.truncated"] is False for i in infos)
    assert (rew > 0).all()  # r1 = 10 for l < 0.25 beats -l^2


def test_bootstrap_touch_reports_a_touch_as_a_time_out():
    """bootstrap_touch: a touching snake ends with TimeLimit.truncated True (SB3 then adds gamma * V(terminal obs));
    a snake far from its target goes on."""
    env = SnakeVecEnv(2, controller="torque", env_params=SHORT, bootstrap_touch=True)
    env.reset()
    targets = torch.tensor([[0.0, 5.0], [0.0, 5.0]], dtype=env.task.dtype)  # (2, k): snake 0's under its head
    env.task.reset(targets=targets)
    _, rew, dones, infos = env.step(np.full((2, 3), 0.1, dtype=np.float32))
    assert dones.tolist() == [True, False] and rew[0] > 0
    assert infos[0]["reached"] and not infos[0]["destroyed"] and infos[0]["TimeLimit.truncated"] is True
    assert "TimeLimit.truncated" not in infos[1]


def test_seed_picks_the_targets():
    a, b, c = (SnakeVecEnv(4, controller="cpg", env_params=SHORT) for _ in range(3))
    a.seed(5), b.seed(5), c.seed(6)
    oa, ob, oc = a.reset(), b.reset(), c.reset()
    np.testing.assert_array_equal(oa, ob)
    assert not np.array_equal(oa, oc)


def test_monitor_and_normalize_wrappers():
    """Under VecMonitor and VecNormalize: episodes of 3 steps end together, and the terminal observation the adapter
    hands up is the episode's last one (not the restart's), normalised like the others."""
    inner = SnakeVecEnv(4, controller="dts", env_params=SHORT)
    raw_terminal = []
    step_wait = inner.step_wait

    def capture():
        out = step_wait()
        raw_terminal.append([i["terminal_observation"].copy() for i in out[3] if "terminal_observation" in i])
        return out

    inner.step_wait = capture
    env = VecNormalize(VecMonitor(inner), gamma=0.99)
    env.reset()
    ends = []
    for k in range(7):
        obs, rew, dones, infos = env.step(np.stack([env.action_space.sample() for _ in range(4)]))
        assert np.isfinite(obs).all() and np.isfinite(rew).all()
        if dones.any():
            ends.append(k)
            assert all(i["episode"]["l"] == 3 for i in infos)
            restart = env.get_original_obs()
            for j, info in enumerate(infos):
                np.testing.assert_allclose(info["terminal_observation"], env.normalize_obs(raw_terminal[-1][j]),
                                           rtol=1e-6)
                assert not np.allclose(raw_terminal[-1][j], restart[j])  # the snake had moved; the restart is new
    assert ends == [2, 5]  # same-step autoreset: no restart step between episodes


def test_exported_policy_acts_as_sb3_predicts(tmp_path):
    env = VecNormalize(VecMonitor(SnakeVecEnv(8, controller="dts", env_params=SHORT)))
    model = PPO("MlpPolicy", env, n_steps=8, batch_size=32, n_epochs=2, seed=0, device="cpu")
    model.learn(64)
    cfg = task_config(8, "dts", "3x3", env_params=SHORT)  # the config SnakeVecEnv built its task from
    path = export_checkpoint(model, env, cfg, tmp_path / "checkpoint.pt", model.num_timesteps)
    ck = ckpt_io.load(path)
    assert ck["policy_format"] == "sb3" and ck["identity"] == {"controller": "dts", "snake": "3x3"}
    # evaluate.py rebuilds the snake it was trained on (3x3, L = 6), not a default one
    from spikingsoft.config import build_task
    from spikingsoft.errors import ConfigError

    assert build_task(ck["config"]).snake.cfg == env.venv.unwrapped.task.snake.cfg
    bare = {"controller": {"name": "dts"}, "snake": {"segments": 3, "nodes": 3}, "env": SHORT, "seed": 0}
    with pytest.raises(ConfigError) as e:  # SnakeConfig's bare default length (3 m) is not the 3x3 config's
        export_checkpoint(model, env, bare, tmp_path / "bare.pt", model.num_timesteps)
    assert str(e.value) == ("cfg's snake (3x3, L = 3 m) is not the env's (3x3, L = 6 m); export with the env's own "
                            "config, spikingsoft.gym_env.task_config(num_envs, controller, snake, ...).")
    assert not (tmp_path / "bare.pt").exists()
    raw = env.venv.reset()
    env.training = False
    want, _ = model.predict(env.normalize_obs(raw), deterministic=True)
    want = np.clip(want, -3.25, 3.25)
    got = checkpoint_policy(env.venv.unwrapped.task, ck)(torch.as_tensor(raw)).numpy()
    np.testing.assert_allclose(got, want, atol=1e-5)
    # sampled: SB3's Gaussian around the same mean (log std exported), clipped to the box
    big = torch.as_tensor(np.repeat(raw[:1], 4000, axis=0))
    torch.manual_seed(0)
    draws = checkpoint_policy(env.venv.unwrapped.task, ck, sample=True)(big).numpy()
    std = model.policy.log_std.detach().exp().numpy()
    inner = np.abs(want[0]) < 3.25 - 3 * std
    np.testing.assert_allclose(draws.mean(0)[inner], want[0][inner], atol=0.1)
    np.testing.assert_allclose(draws.std(0)[inner], std[inner], rtol=0.1)
    # a checkpoint exported without the log std still plays deterministically; sampling it is refused
    old = {**ck, "actor": {k: v for k, v in ck["actor"].items() if k != "log_std"}}
    np.testing.assert_allclose(checkpoint_policy(env.venv.unwrapped.task, old)(torch.as_tensor(raw)).numpy(), got)
    with pytest.raises(ConfigError, match="has no log std"):
        checkpoint_policy(env.venv.unwrapped.task, old, sample=True)
