"""`train.py ppo=sb3`: Stable-Baselines3's PPO writing a train.py run folder (checkpoint, logs, snapshots, resume)."""

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

pytest.importorskip("stable_baselines3")

from spikingsoft.config import build_task  # noqa: E402
from spikingsoft.errors import ConfigError  # noqa: E402
from spikingsoft.evaluation import checkpoint_policy, evaluation_targets, run_episodes  # noqa: E402
from spikingsoft.gym_env import compose_config  # noqa: E402
from spikingsoft.training import checkpoint as ckpt_io  # noqa: E402
from spikingsoft.training.logs import read_scalars  # noqa: E402
from spikingsoft.training.run import make_trainer  # noqa: E402
from spikingsoft.sb3.trainer import SB3Config  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def tiny_cfg(total=48, **ppo):
    """4 snakes, 20 Hz control, 3-step rollouts of 4 snakes (12 frames), 0.4 s episodes."""
    return {
        "controller": {"name": "dts"}, "snake": {"segments": 3, "nodes": 3},
        "env": {"compile": False, "control_hz": 20.0},
        "ppo": {"trainer": "sb3", "total_frames": total, "steps_per_env": 3, "time_limit": 0.4, "epochs": 2,
                "minibatch_size": 6, "checkpoint_every": 1, **ppo},
        "num_envs": 4, "dtype": "float32", "device": "cpu", "seed": 0,
    }


def test_run_folder_checkpoint_logs_snapshots_and_resume(tmp_path):
    t = make_trainer(tiny_cfg(total=36, snapshots=[20], target_kl=0.03), tmp_path)
    assert (t.model.n_steps, t.model.batch_size, t.model.n_epochs, t.model.target_kl) == (3, 6, 2, 0.03)
    t.train(progress=False)
    ck = ckpt_io.load(tmp_path)
    assert ck["policy_format"] == "sb3" and ck["trainer"] == "sb3"
    assert (ck["frames"], ck["iteration"]) == (36, 3)
    assert ck["identity"] == {"controller": "dts", "snake": "3x3"} and ck["config"]["ppo"]["trainer"] == "sb3"
    assert (tmp_path / "sb3_model.zip").is_file() and (tmp_path / "vecnormalize.pkl").is_file()
    assert [p.name for p in (tmp_path / "snapshots").iterdir()] == ["checkpoint_24.pt"]
    s = read_scalars(tmp_path)
    assert [(i, v) for i, v in s["frames"]] == [(1, 12), (2, 24), (3, 36)]
    assert {"episode_reward", "success_rate", "entropy", "loss_critic", "kl_approx", "fps"} <= set(s)
    assert all(v < 0 for _, v in s["episode_reward"])  # the paper's unscaled reward: -l^2 dominates at 0.4 s
    assert s["lr"][0][1] == pytest.approx(3e-4)
    # the exported policy plays in our evaluation
    task = build_task({**tiny_cfg(), "num_envs": 2})
    raw = task.reset()
    act = checkpoint_policy(task, ck)(raw)
    t.env.training = False
    want, _ = t.model.predict(t.env.normalize_obs(raw.numpy()), deterministic=True)
    lo, hi = task.controller.action_bounds
    assert act.shape == (2, 6)
    np.testing.assert_allclose(act.numpy(), np.clip(want, lo, hi), atol=1e-5)  # SB3's own clipped action
    # resume: SB3's model continues from its frames, the curves stay single-valued
    cfg = ck["config"]
    cfg["ppo"]["total_frames"] = 60
    r = make_trainer(cfg, tmp_path, resume=ck)
    assert (r.frames, r.iteration) == (36, 3)
    r.train(progress=False)
    assert ckpt_io.load(tmp_path)["frames"] == 60
    assert [i for i, _ in read_scalars(tmp_path)["frames"]] == [1, 2, 3, 4, 5]


def test_log_std_init_sets_the_gaussians_initial_std_and_is_exported(tmp_path):
    t = make_trainer(tiny_cfg(total=12, log_std_init=-1.0), tmp_path)
    assert torch.allclose(t.model.policy.log_std.detach(), torch.full((6,), -1.0))
    t.train(progress=False)
    ck = ckpt_io.load(tmp_path)
    exported = ck["actor"]["log_std"]  # one update of 12 frames moves it a little, not back to SB3's 0
    assert torch.allclose(exported, t.model.policy.log_std.detach()) and (exported < -0.9).all()


def test_gsde_trains_exports_its_mean_and_refuses_sampled_play(tmp_path):
    t = make_trainer(tiny_cfg(total=12, use_sde=True, sde_sample_freq=2, log_std_init=-1.5), tmp_path)
    assert (t.model.use_sde, t.model.sde_sample_freq) == (True, 2)
    assert t.model.policy.log_std.shape == (64, 6)  # the noise matrix over the 64 last hidden features
    t.train(progress=False)
    ck = ckpt_io.load(tmp_path)
    assert ck["config"]["sb3"]["exploration"] == "gsde"
    task = build_task({**tiny_cfg(), "num_envs": 4})
    raw = task.reset()
    t.env.training = False
    want, _ = t.model.predict(t.env.normalize_obs(raw.numpy()), deterministic=True)
    lo, hi = task.controller.action_bounds
    got = checkpoint_policy(task, ck)(raw).numpy()
    np.testing.assert_allclose(got, np.clip(want, lo, hi), atol=1e-5)
    with pytest.raises(ConfigError, match=r"explored with gSDE \(ppo.use_sde=true\).*use policy=trained"):
        checkpoint_policy(task, ck, sample=True)


def test_linear_schedule_reaches_lr_min():
    from spikingsoft.sb3.trainer import LinearLR

    lr = LinearLR(3e-4, 1e-5, linear=True)
    assert lr(1.0) == pytest.approx(3e-4) and lr(0.5) == pytest.approx(1.5e-4) and lr(0.0) == pytest.approx(1e-5)
    assert LinearLR(3e-4)(0.1) == pytest.approx(3e-4)


def test_ppo_sb3_composes_sb3s_recipe():
    cfg = compose_config("dts", "3x3", ["ppo=sb3"])
    assert cfg["num_envs"] == 16 and cfg["ppo"]["trainer"] == "sb3" and cfg["threads"] == 1
    c = SB3Config.from_dict(cfg["ppo"])
    assert (c.steps_per_env, c.minibatch_size, c.epochs, c.lr, c.lr_schedule, c.lr_min, c.entropy_coeff,
            c.time_limit, c.target_kl) == (512, 64, 10, 3e-4, "linear", 0.0, 0.0, 50.0, None)
    assert c.snapshots == (1_000_000, 3_000_000)
    assert dataclasses.replace(c, snapshots=()) == SB3Config()  # the dataclass's defaults are the config's


@pytest.mark.parametrize("patch, needle", [
    ({"lr_schedule": "kl"}, "ppo.lr_schedule='kl' is not valid with ppo=sb3; accepted: fixed, linear."),
    ({"reward_scale": 0.01}, "unknown ppo setting(s) ['reward_scale']"),
    ({"minibatch_size": 0}, "ppo.minibatch_size=0 is not valid: it must be a whole number >= 1."),
    ({"trainer": "jax"}, "ppo.trainer='jax' is not valid; accepted: torchrl, sb3."),
    ({"target_kl": -0.01}, "ppo.target_kl=-0.01 is not valid: it must be a positive number or null."),
    ({"log_std_init": 9}, "ppo.log_std_init=9 is not valid: it must be a number in [-5, 5]"),
    ({"use_sde": "yes"}, "ppo.use_sde='yes' is not valid: it must be true or false."),
    ({"sde_sample_freq": 0}, "ppo.sde_sample_freq=0 is not valid: it must be -1 (once per rollout) or a whole"),
])
def test_config_errors_are_one_sentence(tmp_path, patch, needle):
    with pytest.raises(ConfigError) as e:
        make_trainer(tiny_cfg(**patch), tmp_path)
    assert needle in str(e.value)


def test_resuming_an_sb3_compare_export_is_refused(tmp_path):
    t = make_trainer(tiny_cfg(total=12), tmp_path)
    t.train(progress=False)
    ck = ckpt_io.load(tmp_path)
    old = {**ck, "config": {**ck["config"], "ppo": {"algorithm": "stable-baselines3 PPO"}}}
    with pytest.raises(ConfigError, match="exported by an earlier benchmarks/sb3_compare.py"):
        make_trainer(old["config"], tmp_path, resume=old)


def test_train_py_ppo_sb3_cli(tmp_path):
    out = tmp_path / "run"
    args = [sys.executable, "train.py", "ppo=sb3", "num_envs=4", "ppo.steps_per_env=3", "ppo.total_frames=12",
            "ppo.time_limit=0.4", "env.control_hz=20", "env.compile=false", "threads=1", f"hydra.run.dir={out}"]
    done = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert ckpt_io.load(out)["frames"] == 12
    bad = subprocess.run([*args[:2], "ppo=sb3", "ppo.lr_schedule=kl", f"hydra.run.dir={tmp_path / 'bad'}"],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert bad.returncode != 0 and "Traceback" not in bad.stderr
    assert bad.stderr.strip().splitlines()[-1] == \
        "error: ppo.lr_schedule='kl' is not valid with ppo=sb3; accepted: fixed, linear."


@pytest.mark.slow  # the baseline, not the default path: minutes of training, run by hand (pytest -m slow)
def test_sb3_trainer_learns_on_the_batched_snake(tmp_path):
    """train.py's ppo=sb3 improves on its untrained policy (the task of test_learning: targets ahead)."""
    torch.set_num_threads(2)
    easy = {"target_center": [3.0, 0.0], "target_radius": 2.0, "compile": False}
    cfg = {"controller": {"name": "dts"}, "snake": {"segments": 3, "nodes": 3}, "env": easy, "num_envs": 64,
           "dtype": "float32", "device": "cpu", "seed": 0,
           "ppo": {"trainer": "sb3", "total_frames": 64 * 16 * 60, "steps_per_env": 16, "minibatch_size": 256,
                   "lr": 1e-3, "time_limit": 15.0, "checkpoint_every": 100, "snapshots": [1]}}
    targets = evaluation_targets(256, seed=11, center=(3.0, 0.0), radius=2.0)

    def score(path):  # an exported checkpoint, played by our evaluation on fixed targets
        ck = ckpt_io.load(path)
        task = build_task({**cfg, "num_envs": 256, "env": {**easy, "time_limit": 15.0}}, seed=5)
        return run_episodes(task, checkpoint_policy(task, ck), targets).metrics()

    make_trainer(cfg, tmp_path).train(progress=False)
    before = score(next((tmp_path / "snapshots").iterdir()))  # after the first update of 1024 frames
    after = score(tmp_path)
    print("before", before, "\nafter", after)
    # The run's weights differ with the CPU and the thread count (float round-off grows through training), so the
    # margins are what every setting we measured clears: on these 256 targets, seed 0 on two threads (this test, an
    # AMD EPYC) gained 0.07 success and 14% reward, seeds 0-2 on one thread 0.08-0.37 and 19-23%; on 64 targets
    # (the test until 2026-12-17, commit 28a3104) seed 0 gained 0.09 and 16% here and passed a 0.1 / 15% bar on
    # another CPU. An update that does not learn gains neither.
    assert after["success_rate"] >= before["success_rate"] + 0.05, (before, after)
    assert after["total_reward_mean"] > before["total_reward_mean"] + 0.10 * abs(before["total_reward_mean"])
