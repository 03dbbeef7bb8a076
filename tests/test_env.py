"""The target-reaching task and its TorchRL env."""

import math
import re

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from spikingsoft.cli import check_group_overrides
from spikingsoft.config import build_env, build_task
from spikingsoft.errors import ConfigError
from snake_shapes import mid_step_touch


def cfg(controller="dts", snake=(3, 3), num_envs=2, **env):
    c = {"name": controller}
    if controller == "torque":
        c["torque_limit"] = env.pop("torque_limit", 0.1)
    return {
        "controller": c, "snake": {"segments": snake[0], "nodes": snake[1]},
        "env": {"compile": False, **env}, "num_envs": num_envs, "dtype": "float64", "seed": 0,
    }


def test_observation_layout_dts_3x3():
    task = build_task(cfg())
    assert task.obs_dim == 23 and task.action_dim == 6
    target = torch.tensor([[2.0, -1.0], [5.0, 3.0]], dtype=torch.float64).T
    task.reset(targets=target)
    u = torch.tensor([[0.1, 0.2], [0.3, 0.4], [0.5, 0.6]], dtype=torch.float64)  # (m, B)
    task.ctrl = (u, torch.zeros_like(u))
    obs = task.observation()
    node_x = -torch.arange(10, dtype=torch.float64) / 3.0  # straight snake along -x from the origin, L = 3
    assert obs.shape == (2, 23)
    assert torch.allclose(obs[0, :10], 2.0 - node_x)
    assert torch.allclose(obs[0, 10:20], torch.full((10,), -1.0, dtype=torch.float64))
    assert torch.allclose(obs[1, :10], 5.0 - node_x) and torch.allclose(obs[1, 10:20], torch.full((10,), 3.0,
                                                                                                    dtype=torch.float64))
    assert obs[:, 20:].tolist() == u.T.tolist()


@pytest.mark.parametrize("controller,dim", [("torque", 20), ("cpg", 20), ("dts", 23)])
def test_observation_size(controller, dim):
    assert build_task(cfg(controller)).obs_dim == dim


@pytest.mark.parametrize(
    "l,destroyed,expected",
    [(0.05, False, 10 + 250 - 0.0025), (0.2, False, 10 - 0.04), (0.3, False, 5 - 0.09), (0.7, False, 1 - 0.49),
     (2.0, False, -4.0), (0.3, True, 5 - 0.09 - 5000)],
)
def test_reward_tiers(l, destroyed, expected):
    task = build_task(cfg())
    r = task.reward(torch.tensor([l], dtype=torch.float64), torch.tensor([destroyed]))
    assert r.item() == pytest.approx(expected)


def test_success_is_detected_mid_step():
    """The head touches the target at substep k* of the first env step: the episode terminates with
    game time k*·dt, and the snake is frozen at the touch."""
    task = build_task(cfg("torque", num_envs=1))
    gamma = torch.tensor([0.1, -0.1, 0.1], dtype=torch.float64)
    # a target just out of reach at the start, which the head's path (501, 2) enters mid-step
    target, heads, k_star = mid_step_touch(task, gamma)
    dist = (heads - target).norm(dim=1)
    assert 10 < k_star < task.substeps, "the chosen target must be touched mid-step"
    task.reset(targets=target[:, None])
    r = task.step(gamma[None])
    assert r.terminated.item() and not r.truncated.item() and r.info["reached"].item()
    assert r.info["game_time"].item() == pytest.approx(k_star * 1e-3)
    assert r.info["head_distance"].item() == pytest.approx(dist[k_star].item(), abs=1e-12)
    assert r.reward.item() == pytest.approx(10 - dist[k_star].item() ** 2)


def test_touch_without_ending_the_episode():
    """end_at_touch=False: the same touch is recorded (reached, game time) but the episode and the snake go on."""
    task = build_task(cfg("torque", num_envs=1))
    gamma = torch.tensor([[0.1, -0.1, 0.1]], dtype=torch.float64)
    target = task.snake.initial_state(1).x[:2, 0] + torch.tensor([[0.2], [0.0]], dtype=torch.float64)
    ends = {}
    for end in (True, False):
        t = build_task(cfg("torque", num_envs=1, end_at_touch=end))
        t.reset(targets=target)
        r = t.step(gamma)
        ends[end] = (r, t.rod.x.clone(), float(r.info["active_substeps"]))
    (r1, x1, act1), (r2, x2, act2) = ends[True], ends[False]
    assert r1.terminated.item() and not r2.terminated.item() and r2.info["reached"].item()
    assert 0 < r1.info["game_time"].item() < 0.5 and r2.info["game_time"].item() == 0.5  # touch; its step's end
    assert act1 < task.substeps == act2 and float((x1 - x2).abs().max()) > 1e-4  # frozen vs moving on
    assert r2.reward.item() == pytest.approx(task.reward(r2.info["head_distance"], r2.info["destroyed"]).item())


def test_staggered_start_spreads_time_limit_resets():
    task = build_task(cfg("torque", num_envs=64, time_limit=2.0, stagger_start=True))
    first = task.steps.clone()
    assert 0 <= int(first.min()) and int(first.max()) < task.max_steps == 4 and len(set(first.tolist())) == 4
    r = task.step(torch.zeros(64, 3, dtype=torch.float64))
    assert torch.equal(r.truncated, first + 1 >= 4)  # those drawn at the last step end now, the others later
    task.reset(r.truncated)
    assert (task.steps[r.truncated] == 0).all()  # a partial reset starts a whole episode


def test_destruction_of_one_env_leaves_the_others_unchanged():
    def run(middle):
        task = build_task(cfg("torque", num_envs=3, torque_limit=50.0))
        a = torch.tensor([[0.05, -0.05, 0.05], middle, [0.02, 0.02, -0.05]], dtype=torch.float64)
        r = task.step(a)
        return task, r

    calm, r_calm = run([0.05, -0.05, 0.05])
    wild, r_wild = run([50.0, -50.0, 50.0])  # the paper's literal torque range
    assert r_wild.info["destroyed"].tolist() == [False, True, False] and r_wild.terminated[1]
    assert r_wild.reward[1] < -5000 + 1
    for a, b in zip(calm.rod, wild.rod):
        assert torch.equal(a[..., [0, 2]], b[..., [0, 2]])
        assert torch.isfinite(b).all()
    assert torch.equal(r_calm.obs[[0, 2]], r_wild.obs[[0, 2]])
    assert torch.isfinite(r_wild.obs).all()


def test_truncation_at_time_limit_and_partial_reset():
    task = build_task(cfg("torque", num_envs=3, time_limit=1.0, control_hz=10.0))
    a = torch.zeros(3, 3, dtype=torch.float64)
    for k in range(10):
        r = task.step(a)
        assert r.truncated.all() == (k == 9)
    before = [t.clone() for t in task.rod]
    target_before = task.target.clone()
    task.reset(torch.tensor([False, True, False]))
    assert task.steps.tolist() == [10, 0, 10]
    assert torch.equal(task.target[:, [0, 2]], target_before[:, [0, 2]])
    assert not torch.equal(task.target[:, 1], target_before[:, 1])
    for a_, b_ in zip(before, task.rod):
        assert torch.equal(a_[..., [0, 2]], b_[..., [0, 2]])


def test_targets_fill_the_disk():
    task = build_task(cfg(num_envs=1))
    t = task.sample_targets(20000)
    r = (t - torch.tensor([[4.0], [0.0]], dtype=torch.float64)).norm(dim=0)
    assert r.max() <= 8.0
    assert (r < 4.0).double().mean().item() == pytest.approx(0.25, abs=0.02)  # area-uniform
    assert t[0].mean().item() == pytest.approx(4.0, abs=0.1)


def segment_area(R: float, d: float) -> float:
    """Area of the part of a disk of radius R beyond a chord at distance d from its centre."""
    return R * R * math.acos(d / R) - d * math.sqrt(R * R - d * d)


def test_behind_share_draws_that_share_of_targets_behind_the_start():
    plain = build_task(cfg(num_envs=1)).sample_targets(1000)
    assert torch.equal(build_task(cfg(num_envs=1, behind_share=0.0)).sample_targets(1000), plain)  # unchanged
    behind = build_task(cfg(num_envs=1, behind_share=1.0)).sample_targets(40000)
    r = (behind - torch.tensor([[4.0], [0.0]], dtype=torch.float64)).norm(dim=0)
    assert behind[0].max() < 0 and r.max() <= 8.0
    # uniform over the circular segment x < 0 (chord 4 m from the centre): its part beyond x = -2 (chord at 6 m)
    assert (behind[0] < -2).double().mean().item() == pytest.approx(segment_area(8, 6) / segment_area(8, 4), abs=0.01)
    assert behind[1].mean().item() == pytest.approx(0.0, abs=0.05)
    mixed = build_task(cfg(num_envs=1, behind_share=0.4)).sample_targets(40000)
    own = segment_area(8, 4) / (math.pi * 64)  # the whole disk's share behind the start, about 0.195
    assert (mixed[0] < 0).double().mean().item() == pytest.approx(0.4 + 0.6 * own, abs=0.01)


@pytest.mark.parametrize("share, needle", [
    (1.5, "behind_share=1.5 is not valid: it must be a share in [0, 1]."),
    ("x", "behind_share='x' is not valid"),
])
def test_behind_share_out_of_range_is_refused(share, needle):
    with pytest.raises(ConfigError, match=re.escape(needle)):
        build_task(cfg(num_envs=1, behind_share=share))


def test_behind_share_needs_a_disk_that_reaches_behind_the_start():
    with pytest.raises(ConfigError, match=r"behind_share=0.5 needs targets behind the start \(x < 0\)"):
        build_task(cfg(num_envs=1, behind_share=0.5, target_center=[9.0, 0.0]))


def test_seeded_runs_reproduce_exactly():
    def run(seed=7):
        env = build_env(cfg(num_envs=2, control_hz=20.0))
        env.set_seed(seed)
        torch.manual_seed(3)
        return env.rollout(3, break_when_any_done=False)

    a, b, c = run(), run(), run(seed=8)
    assert torch.equal(a["next", "observation"], b["next", "observation"])
    assert torch.equal(a["target"], b["target"])
    assert not torch.equal(a["target"], c["target"])  # the seed is what picks the targets


@pytest.mark.parametrize("controller", ["dts", "torque", "cpg"])
@pytest.mark.parametrize("snake", [(3, 3), (1, 3)])
def test_check_env_specs(controller, snake):
    env = build_env(cfg(controller, snake, num_envs=2, control_hz=20.0, time_limit=0.1))
    check_env_specs(env)


def test_env_partial_reset_through_mask():
    env = build_env(cfg("torque", num_envs=3, control_hz=20.0, time_limit=0.1))
    td = env.reset()
    td = env.rollout(2, break_when_any_done=False, auto_reset=False, tensordict=td)
    # time limit 0.1 s = 2 steps: everyone is done; reset only env 0
    state_before = [t.clone() for t in env.task.rod]
    reset_td = td[:, -1]["next"].clone()
    reset_td.set("_reset", torch.tensor([[True], [False], [False]]))
    out = env.reset(reset_td)
    assert env.task.steps.tolist() == [0, 2, 2]
    for a, b in zip(state_before, env.task.rod):
        assert torch.equal(a[..., 1:], b[..., 1:])
    assert out["observation"].shape == (3, 20)


def test_nan_action_does_not_reach_the_physics():
    """A NaN action plays as no torque (its snake steps as with a zero action) and leaves its batch-mate alone."""
    actions = torch.tensor([[float("nan")] * 3, [0.05, 0.05, 0.05]], dtype=torch.float64)
    r = build_task(cfg("torque", num_envs=2, control_hz=20.0)).step(actions)
    zero = build_task(cfg("torque", num_envs=2, control_hz=20.0)).step(torch.zeros_like(actions))
    assert torch.isfinite(r.obs).all() and not r.terminated.any()
    assert torch.equal(r.obs[0], zero.obs[0]) and torch.equal(r.reward[0], zero.reward[0])
    assert not torch.equal(r.obs[1], zero.obs[1])  # the second snake's torques did act


@pytest.mark.parametrize(
    "argv,needle",
    [(["controller=lif"], "controller=lif is not a known controller; accepted: cpg, dts, torque."),
     (["snake=3x0"], "snake=3x0 is not a known snake; accepted: 1x3, 3x3, 3x6, 5x3"),
     (["-m", "snake=1x3,4x4"], "snake=4x4 is not a known snake"),
     (["controller=dts", "snake.nodes=4", "seed=3"], None)],
)
def test_cli_group_choices(argv, needle):
    msg = check_group_overrides(argv)
    assert (msg is None) if needle is None else (needle in msg)


def test_missing_launcher_plugin_is_one_sentence(monkeypatch):
    from spikingsoft import cli

    monkeypatch.setitem(cli.LAUNCHER_PLUGINS, "slurm", ("hydra_plugins.not_installed_here", "pip install X"))
    assert cli.check_launcher(["-m", "hydra/launcher=slurm", "seed=0,1"]) == (
        "hydra/launcher=slurm needs an optional plugin that is not installed; install it with pip install X.")
    assert cli.check_launcher(["-m", "hydra/launcher=local"]) is None  # joblib is in the test extra


def test_output_folder_probe_survives_runs_started_together(tmp_path):
    """Two train.py started at once share ./outputs; with one shared probe file a run deleted the other's probe
    and stopped with 'cannot be written (No such file or directory)'. Probe from 8 threads at once."""
    from concurrent.futures import ThreadPoolExecutor

    from spikingsoft import cli

    folder = tmp_path / "outputs"
    with ThreadPoolExecutor(8) as pool:
        answers = list(pool.map(lambda _: cli.check_output_dir([f"hydra.run.dir={folder}"]), range(2000)))
    assert answers == [None] * 2000
    assert list(folder.iterdir()) == []  # no probe left behind
    blocked = tmp_path / "file"
    blocked.write_text("")
    assert cli.check_output_dir([f"hydra.run.dir={blocked}/run"]) == (
        f"the output folder '{blocked}/run' cannot be written (Not a directory); choose another with "
        "hydra.run.dir=... (or hydra.sweep.dir=... for -m).")


@pytest.mark.parametrize(
    "patch,needle",
    [({"dtype": "float16"}, "dtype='float16' is not valid; accepted: float32, float64."),
     ({"device": "tpu"}, "device='tpu'"),
     ({"num_envs": 0}, "num_envs=0 is not valid"),
     ({"env": {"time_limit": -1}}, "env.time_limit=-1 is not valid"),
     ({"env": {"control_hz": 3.0}}, "one env step must be a whole number of substeps"),
     ({"env": {"horizon": 3}}, "unknown env setting(s) ['horizon']"),
     ({"snake": {"segments": 3, "nodes": 0}}, "snake.nodes=0 is not valid"),
     ({"snake": {"segmnets": 3}}, "unknown snake setting(s) ['segmnets']"),
     # values of the wrong type or shape, caught before anything is built
     ({"num_envs": 2.5}, "num_envs=2.5 is not valid: it must be a whole number >= 1."),
     ({"seed": "abc"}, "seed='abc' is not valid: it must be a whole number."),
     ({"snake": {"poisson_ratio": "abc"}}, "snake.poisson_ratio='abc' is not valid: it must be a number."),
     ({"snake": {"dilatation_bounds": 5}}, "snake.dilatation_bounds=5 is not valid: it must be a list of 2 numbers."),
     ({"snake": {"kinetic_mu_ratios": [1]}}, "snake.kinetic_mu_ratios=[1] is not valid: it must be a list of 3"),
     ({"snake": {"friction": "maybe"}}, "snake.friction='maybe' is not valid: it must be true or false."),
     ({"snake": {"damping": -1}}, "snake.damping=-1 is not valid: it must be a number >= 0."),
     ({"env": {"target_center": [1]}}, "env.target_center=[1] is not valid: it must be a list of 2 numbers."),
     ({"env": {"reward_tiers": 5}}, "env.reward_tiers=5 is not valid: it must be a list whose items are each"),
     ({"controller": {"name": "dts", "bound": "abc"}}, "controller.bound='abc' is not valid: it must be a number."),
     ({"controller": {"name": "torque", "torque_limit": "x"}}, "controller.torque_limit='x' is not valid")],
)
def test_config_errors_are_one_sentence(patch, needle):
    c = cfg()
    for k, v in patch.items():
        c[k] = {**c[k], **v} if isinstance(v, dict) and k != "env" else v
    with pytest.raises(ConfigError) as e:
        build_task(c)
    assert needle in str(e.value) and str(e.value).count(". ") == 0
