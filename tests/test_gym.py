"""The gymnasium vector adapter."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.passive_env_checker import check_action_space, check_observation_space

import spikingsoft.gym_env  # noqa: F401  (registers the id)
from snake_shapes import straight
from spikingsoft.errors import ConfigError


def make(**kw):
    kw.setdefault("env_params", {"control_hz": 20.0, "time_limit": 0.15})
    return gym.make_vec("SpikingSoft/Snake-v0", num_envs=3, **kw)


def test_spaces_and_shapes():
    envs = make(controller="dts")
    check_observation_space(envs.single_observation_space)
    check_action_space(envs.single_action_space)
    assert envs.single_observation_space.shape == (23,) and envs.single_action_space.shape == (6,)
    assert envs.single_action_space.low.min() == -3.25 and envs.single_action_space.high.max() == 3.25
    obs, info = envs.reset(seed=1)
    assert obs.dtype == np.float32 and obs.shape == (3, 23) and envs.observation_space.contains(obs)
    obs, rew, term, trunc, info = envs.step(envs.action_space.sample())
    assert rew.shape == (3,) and term.dtype == bool and trunc.dtype == bool
    assert set(info) >= {"head_distance", "silence", "reached", "destroyed", "game_time"}


def test_seed_determinism():
    a, b = make(controller="cpg"), make(controller="cpg")
    oa, _ = a.reset(seed=5)
    ob, _ = b.reset(seed=5)
    np.testing.assert_array_equal(oa, ob)
    act = np.full((3, 6), 0.7, dtype=np.float32)
    np.testing.assert_array_equal(a.step(act)[0], b.step(act)[0])
    oc, _ = make(controller="cpg").reset(seed=6)
    assert not np.array_equal(oa, oc)  # the seed picks the targets


def test_same_step_autoreset_keeps_final_obs_and_info():
    envs = make(controller="torque", autoreset_mode="same_step")
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    envs.reset(seed=0)
    act = np.full((3, 3), 0.1, dtype=np.float32)
    for k in range(3):  # time limit 0.15 s at 20 Hz = 3 steps
        obs, rew, term, trunc, info = envs.step(act)
        assert trunc.all() == (k == 2) and ("final_obs" in info) == (k == 2)
    assert info["_final_obs"].all() and info["_final_info"].all()
    assert straight(obs) and not straight(info["final_obs"])  # the returned obs is the fresh episode's
    assert (info["final_info"]["head_distance"] != info["head_distance"]).all()
    # the ended episode's head distance is the one its last observation shows (target - head)
    np.testing.assert_allclose(info["final_info"]["head_distance"],
                               np.hypot(info["final_obs"][:, 0], info["final_obs"][:, 10]), rtol=1e-5)


def test_next_step_autoreset_is_the_default():
    envs = make(controller="torque")
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    envs.reset(seed=0)
    act = np.full((3, 3), 0.1, dtype=np.float32)
    for k in range(3):
        obs, rew, term, trunc, info = envs.step(act)
    assert trunc.all() and "final_obs" not in info and not straight(obs)  # the last observation of the episode
    ended = obs.copy()
    np.testing.assert_allclose(info["head_distance"], np.hypot(obs[:, 0], obs[:, 10]), rtol=1e-5)
    obs, rew, term, trunc, info = envs.step(act)  # restarts: action ignored, reward 0, flags down
    assert straight(obs) and (rew == 0).all() and not term.any() and not trunc.any()
    assert not np.allclose(obs, ended) and (info["game_time"] == 0).all()
    obs, rew, term, trunc, info = envs.step(act)  # the fresh episode's first real step
    assert not straight(obs) and (rew < 0).all()


def test_gymnasium_vector_wrappers_stack():
    """What a training script stacks: episode statistics, observation and reward normalisation, clipping."""
    from gymnasium.wrappers import vector as wv

    envs = make(controller="dts")
    envs = wv.RecordEpisodeStatistics(envs)
    envs = wv.NormalizeObservation(envs)
    envs = wv.NormalizeReward(envs)
    envs = wv.ClipAction(envs)
    obs, _ = envs.reset(seed=3)
    lengths = []
    for k in range(8):  # 3-step episodes: ends at steps 3 and 7 (step 4 is the restart)
        obs, rew, term, trunc, info = envs.step(envs.action_space.sample() * 2)
        assert np.isfinite(obs).all() and np.isfinite(rew).all()
        if "episode" in info:
            lengths.append((k, info["episode"]["l"].tolist()))
    assert lengths == [(2, [3, 3, 3]), (6, [3, 3, 3])]


def test_single_env_passes_gymnasiums_checker():
    from gymnasium.utils.env_checker import check_env

    env = gym.make("SpikingSoft/Snake-v0", controller="dts", snake="1x3", env_params={"time_limit": 1.0})
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=4)
    assert obs.shape == (9,) and obs.dtype == np.float32 and straight(obs, nodes=4)  # 1x3: elements of 2/3 m too (L = 2)
    steps, done = 0, False
    while not done:
        obs, rew, term, trunc, info = env.step(env.action_space.sample())
        assert isinstance(rew, float) and isinstance(info["head_distance"], float)
        steps, done = steps + 1, term or trunc
    assert steps == 2 and trunc and not term  # 1 s at 2 Hz; random actions do not reach a target in 1 s


def test_single_env_matches_the_vector_env():
    """The same seed gives the same target and trajectory in gym.make and gym.make_vec with num_envs=1."""
    kw = {"env_params": {"control_hz": 20.0, "time_limit": 0.15}}
    env = gym.make("SpikingSoft/Snake-v0", controller="cpg", **kw)
    vec = gym.make_vec("SpikingSoft/Snake-v0", num_envs=1, controller="cpg", **kw)
    o1, _ = env.reset(seed=9)
    o2, _ = vec.reset(seed=9)
    np.testing.assert_array_equal(o1, o2[0])
    a = np.array([0.5, -1.0, 0.3, 0.2, 0.9, -0.4], dtype=np.float32)
    for _ in range(2):
        np.testing.assert_array_equal(env.step(a)[0], vec.step(a[None])[0][0])


def test_bad_autoreset_mode_is_refused():
    with pytest.raises(ConfigError, match="autoreset_mode='disabled' is not supported; accepted: next_step, same_step"):
        make(autoreset_mode="disabled")


def test_bad_name_is_refused():
    with pytest.raises(ConfigError, match="controller=lif is not a known controller; accepted: cpg, dts, torque"):
        make(controller="lif")
