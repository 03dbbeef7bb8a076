"""The gymnasium vector adapter."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.passive_env_checker import check_action_space, check_observation_space

import spikingsoft.gym_env  # noqa: F401  (registers the id)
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


def test_same_step_autoreset_keeps_final_obs():
    envs = make(controller="torque")
    envs.reset(seed=0)
    act = np.zeros((3, 3), dtype=np.float32)
    for k in range(3):  # time limit 0.15 s at 20 Hz = 3 steps
        obs, rew, term, trunc, info = envs.step(act)
    assert trunc.all() and "final_obs" in info and info["_final_obs"].all()
    assert not np.array_equal(info["final_obs"], obs)  # the returned obs is the fresh episode's
    # a fresh snake lies straight along -x: neighbouring nodes 1/3 apart
    np.testing.assert_allclose(obs[:, 1] - obs[:, 0], 1 / 3, rtol=1e-6)
    assert not np.allclose(info["final_obs"][:, 1] - info["final_obs"][:, 0], 1 / 3, rtol=1e-6)


def test_bad_name_is_refused():
    with pytest.raises(ConfigError, match="controller=lif is not a known controller; accepted: cpg, dts, torque"):
        make(controller="lif")
