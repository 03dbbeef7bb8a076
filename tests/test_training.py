"""PPO training: smoke run, checkpoints, resume, seeding, kill-and-resume, refusal, joblib multirun."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from spikingsoft.errors import ConfigError
from spikingsoft.training import checkpoint as ckpt_io
from spikingsoft.training.logs import read_scalars
from spikingsoft.training.ppo import Trainer
from small_runs import SMALL, SMALL_SB3

ROOT = Path(__file__).resolve().parent.parent


def tiny_cfg(seed=0, total=48, controller="dts"):
    """4 snakes, 20 Hz control (50 substeps a step), 3-step rollouts: a few seconds per iteration, eager."""
    return {
        "controller": {"name": controller}, "snake": {"segments": 3, "nodes": 3},
        "env": {"compile": False, "control_hz": 20.0},
        "ppo": {"total_frames": total, "steps_per_env": 4, "time_limit": 0.4, "epochs": 2, "minibatch_size": 8,
                "checkpoint_every": 1},
        "num_envs": 4, "dtype": "float32", "device": "cpu", "seed": seed,
    }


def test_smoke_run_writes_checkpoint_and_logs(tmp_path):
    t = Trainer(tiny_cfg(), tmp_path)
    t.train(progress=False)
    ck = ckpt_io.load(tmp_path)
    assert ck["iteration"] == 3 and ck["frames"] == 48
    assert ck["identity"] == {"controller": "dts", "snake": "3x3", "obs_dim": 23, "action_dim": 6}
    s = read_scalars(tmp_path)
    assert [i for i, _ in s["frames"]] == [1, 2, 3]
    # 0.4 s episodes of a random policy never come near a target: every reward term is a penalty
    assert "episode_reward" in s and all(v < 0 for _, v in s["episode_reward"])
    from spikingsoft.training.logs import plot_curves

    png = plot_curves(tmp_path)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert any((tmp_path / "logs" / "tensorboard").rglob("events.out.tfevents*"))


def test_snapshots_are_kept_at_their_frame_marks_and_whitening_trains(tmp_path):
    cfg = tiny_cfg(total=48)
    cfg["ppo"].update(snapshots=[16, 40], obs_norm="whiten", lr_schedule="kl", lr_min=1e-5)
    Trainer(cfg, tmp_path).train(progress=False)
    # 16 frames per iteration: mark 16 is passed by iteration 1 (16 frames), mark 40 by iteration 3 (48 frames)
    assert sorted(p.name for p in (tmp_path / "snapshots").iterdir()) == ["checkpoint_16.pt", "checkpoint_48.pt"]
    snap = ckpt_io.load(tmp_path / "snapshots" / "checkpoint_16.pt")
    assert snap["frames"] == 16 and "W" in {k.split(".")[-1] for k in snap["actor"]}
    s = read_scalars(tmp_path)
    assert "kl_approx" in s and "lr" in s


def test_kl_schedule_divides_or_multiplies_the_rate_by_1_5_within_its_bounds(tmp_path):
    """rsl_rl's rule, by hand: above 2·desired_kl the rate falls by 1.5 (not below lr_min), below desired_kl/2 it
    rises by 1.5 (not above lr_max), in between (and at a KL of exactly 0) it stays."""
    cfg = tiny_cfg()
    cfg["ppo"].update(lr_schedule="kl", lr=3e-3, desired_kl=0.01, lr_min=1e-3, lr_max=4e-3)
    t = Trainer(cfg, tmp_path)
    lr = lambda: t.optim.param_groups[0]["lr"]  # noqa: E731
    for kl, before, after in [(0.03, 3e-3, 2e-3), (0.03, 2e-3, 1e-3 * 4 / 3), (0.03, 1e-3 * 4 / 3, 1e-3),
                              (0.03, 1e-3, 1e-3), (0.004, 1e-3, 1.5e-3), (0.004, 3e-3, 4e-3), (0.004, 4e-3, 4e-3),
                              (0.015, 2e-3, 2e-3), (0.005, 2e-3, 2e-3), (0.0, 2e-3, 2e-3)]:
        t._set_lr(before)
        t._adapt_lr(t.runs[0], kl)
        assert lr() == pytest.approx(after), (kl, before)


@pytest.mark.parametrize("mode", ["diag", "whiten"])
def test_observation_norm_learns_the_batches_statistics_and_whitens_them(mode):
    """Two batches of correlated observations (a shared 4 m offset, small differences, as the snake's coordinates):
    the running mean and variance are the pooled ones, and `whiten` turns the data's covariance into the identity
    (`diag` only its diagonal)."""
    from spikingsoft.training.networks import RunningNorm

    g = torch.Generator().manual_seed(0)
    shared = 4.0 * torch.randn(5000, 1, generator=g, dtype=torch.float64)
    x = shared + 0.1 * torch.randn(5000, 3, generator=g, dtype=torch.float64) @ torch.tensor(
        [[1.0, 0.5, 0.0], [0.0, 1.0, 0.3], [0.0, 0.0, 1.0]], dtype=torch.float64)
    norm = RunningNorm(3, mode=mode, clip=1e9, whiten_eps=0.0).double()
    norm.update(x[:1200])
    norm.update(x[1200:])
    torch.testing.assert_close(norm.mean, x.mean(0))
    torch.testing.assert_close(norm.var, x.var(0, unbiased=False))
    y = norm(x)
    cov = torch.cov(y.T, correction=0)
    if mode == "whiten":
        torch.testing.assert_close(cov, torch.eye(3, dtype=torch.float64), atol=1e-5, rtol=0)  # eps 1e-8 on λ ~ 1e-2
    else:
        torch.testing.assert_close(cov.diagonal(), torch.ones(3, dtype=torch.float64), atol=1e-6, rtol=0)
        assert cov[0, 1] > 0.99  # the shared offset is left in: the features stay correlated


def test_linear_lr_schedule_anneals_with_frames(tmp_path):
    cfg = tiny_cfg(total=48)
    cfg["ppo"].update(lr_schedule="linear", lr=3e-3)
    Trainer(cfg, tmp_path).train(progress=False)
    lrs = [v for _, v in read_scalars(tmp_path)["lr"]]
    # 16 frames per iteration, counted after each rollout (SB3's progress_remaining): the last update runs at 0
    assert lrs == pytest.approx([3e-3 * 32 / 48, 3e-3 * 16 / 48, 0.0])


def test_stop_at_ends_early_on_the_whole_schedule_and_a_resume_finishes_it(tmp_path):
    cfg = tiny_cfg(total=48)
    cfg["ppo"].update(lr_schedule="linear", lr=3e-3)
    t = Trainer(cfg, tmp_path / "a")
    t.train(progress=False, stop_at=20)  # the first iteration at or past 20 frames: the second (32)
    assert ckpt_io.load(tmp_path / "a")["frames"] == 32
    lrs = [v for _, v in read_scalars(tmp_path / "a")["lr"]]
    assert lrs == pytest.approx([3e-3 * 32 / 48, 3e-3 * 16 / 48])  # annealed over 48 frames, not 20
    ck = ckpt_io.load(tmp_path / "a")
    Trainer(ck["config"], tmp_path / "a", resume=ck).train(progress=False)
    Trainer(cfg, tmp_path / "b").train(progress=False)
    a, b = read_scalars(tmp_path / "a"), read_scalars(tmp_path / "b")
    assert [v for _, v in a["lr"]] == pytest.approx([v for _, v in b["lr"]])
    assert [i for i, _ in a["frames"]] == [1, 2, 3]


def test_train_py_stop_at_says_how_to_continue(tmp_path):
    run = tmp_path / "run"
    r = subprocess.run([sys.executable, "train.py", "ppo=smoke", "stop_at=100", f"hydra.run.dir={run}"], cwd=ROOT,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert f"stopped at 128 of 192 frames (stop_at=100), checkpoint written; continue with: python train.py " \
           f"resume={run}" in r.stdout
    assert ckpt_io.load(run)["frames"] == 128 and "stop_at" not in ckpt_io.load(run)["config"]
    r = subprocess.run([sys.executable, "train.py", "ppo=smoke", "stop_at=-1", f"hydra.run.dir={run}2"], cwd=ROOT,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode != 0 and "stop_at=-1" in r.stderr and "Traceback" not in r.stderr


def test_resume_continues_and_same_seed_reproduces(tmp_path):
    a = Trainer(tiny_cfg(total=32), tmp_path / "a")
    a.train(progress=False)
    ck = ckpt_io.load(tmp_path / "a")
    cfg = ck["config"]
    cfg["ppo"]["total_frames"] = 64
    resumed = Trainer(cfg, tmp_path / "a", resume=ck)
    assert resumed.iteration == 2
    resumed.train(progress=False)
    assert [i for i, _ in read_scalars(tmp_path / "a")["frames"]] == [1, 2, 3, 4]
    # the same seed twice gives the same curve and the same weights
    b = Trainer(tiny_cfg(total=32), tmp_path / "b")
    b.train(progress=False)
    assert read_scalars(tmp_path / "a")["loss_critic"][:2] == read_scalars(tmp_path / "b")["loss_critic"]
    wa = ck["actor"]
    for k, v in b.actor.state_dict().items():
        assert torch.equal(v, wa[k]), k
    c = Trainer(tiny_cfg(seed=1, total=32), tmp_path / "c")
    c.train(progress=False)
    assert read_scalars(tmp_path / "c")["loss_critic"] != read_scalars(tmp_path / "b")["loss_critic"]


def test_normaliser_statistics_are_saved_with_the_policy(tmp_path):
    t = Trainer(tiny_cfg(total=16), tmp_path)
    t.train(progress=False)
    ck = ckpt_io.load(tmp_path)
    keys = [k for k in ck["actor"] if k.endswith(("mean", "var", "count"))]
    assert len(keys) == 3
    saved = {k.rsplit(".", 1)[1]: v for k, v in ck["actor"].items() if k.endswith(("mean", "var", "count"))}
    assert int(saved["count"]) == 16  # 4 snakes x 4 steps, learnt once after the rollout
    for k in ("mean", "var", "count"):
        assert torch.equal(saved[k], getattr(t.norm, k)), k
    # observations are target - node coordinates: x for the 10 nodes, then y; a snake starts straight along -x
    # from the origin (nodes 2/3 m apart), so over the first 0.4 s the x entries' mean grows from node to node
    assert (saved["mean"][1:10] - saved["mean"][:9] > 0.3).all() and (saved["var"][:20] > 0).all()


def test_unreadable_and_foreign_checkpoints_are_refused(tmp_path):
    (tmp_path / "checkpoint.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ConfigError, match="cannot be read"):
        ckpt_io.load(tmp_path)
    with pytest.raises(ConfigError, match="no checkpoint at"):
        ckpt_io.load(tmp_path / "missing")
    ck = {"identity": {"controller": "dts", "snake": "3x3"}, "path": "x/checkpoint.pt"}
    with pytest.raises(ConfigError, match="trained with controller=dts snake=3x3, but this run asks for snake=5x3"):
        ckpt_io.check_compatible(ck, {"snake": "5x3"})
    ckpt_io.check_compatible(ck, {"controller": "dts", "snake": "3x3"})


@pytest.mark.parametrize(
    "patch,needle",
    [({"lr": "abc"}, "ppo.lr='abc' is not valid: it must be a number."),
     ({"loss_critic_type": "foo"}, "ppo.loss_critic_type='foo' is not valid; accepted: l1, l2, smooth_l1."),
     ({"clip_epsilon": -1}, "ppo.clip_epsilon=-1 is not valid: it must be positive."),
     ({"entropy_coeff": -1}, "ppo.entropy_coeff=-1 is not valid: it must be >= 0."),
     ({"lmbda": 2}, "ppo.lmbda=2 is not valid: it must lie in [0, 1]."),
     ({"hidden": [64, "a"]}, "ppo.hidden=[64, 'a'] is not valid: it must be a list of whole numbers."),
     ({"epochs": 0}, "ppo.epochs=0 is not valid: it must be a whole number >= 1."),
     ({"distribution": "beta"}, "ppo.distribution='beta' is not valid; accepted: gaussian, tanh_normal."),
     ({"reward_norm": "none"}, "ppo.reward_norm='none' is not valid; accepted: return, scale."),
     ({"init": "xavier"}, "ppo.init='xavier' is not valid; accepted: orthogonal, default."),
     ({"log_std_init": 7}, "ppo.log_std_init=7 is not valid: it must be a number in [-5, 5]"),
     ({"adam_eps": 0}, "ppo.adam_eps=0 is not valid: it must be positive."),
     ({"obs_norm_update": "episode"}, "ppo.obs_norm_update='episode' is not valid; accepted: rollout, step."),
     ({"reward_norm_update": "episode"}, "ppo.reward_norm_update='episode' is not valid; accepted: rollout, step.")],
)
def test_ppo_config_errors_are_one_sentence(patch, needle):
    from spikingsoft.training.ppo import PPOConfig

    with pytest.raises(ConfigError) as e:
        PPOConfig.from_dict(patch)
    assert needle in str(e.value)


def test_checkpoint_without_the_projects_keys_is_refused(tmp_path):
    torch.save({"identity": {"controller": "dts", "snake": "3x3"}}, tmp_path / "checkpoint.pt")
    with pytest.raises(ConfigError, match=r"is not a SpikingSoft checkpoint \(it lacks config, actor\)"):
        ckpt_io.load(tmp_path)


def test_atomic_save_leaves_the_old_file_when_interrupted(tmp_path, monkeypatch):
    p = ckpt_io.save_atomic({"identity": {}, "v": 1}, tmp_path / "checkpoint.pt")

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(torch, "save", boom)
    with pytest.raises(KeyboardInterrupt):
        ckpt_io.save_atomic({"identity": {}, "v": 2}, p)
    monkeypatch.undo()
    assert torch.load(p, weights_only=False)["v"] == 1
    assert list(tmp_path.iterdir()) == [p]


def run_train(args, cwd=ROOT, timeout=600, **popen):
    env = {**os.environ, "HYDRA_FULL_ERROR": "0"}
    return subprocess.run([sys.executable, "train.py", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=env, **popen)




def test_killed_run_resumes_from_its_last_checkpoint(tmp_path):
    run_dir = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "train.py", *SMALL, "ppo.total_frames=100000",
                             f"hydra.run.dir={run_dir}"], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    ck_path = run_dir / "checkpoint.pt"
    deadline = time.time() + 300
    while time.time() < deadline:
        if ck_path.exists() and ckpt_io.load(ck_path)["iteration"] >= 2:
            break
        time.sleep(0.5)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    ck = ckpt_io.load(ck_path)  # readable: never half-written
    it = ck["iteration"]
    assert it >= 2
    r = run_train([f"resume={run_dir}", f"ppo.total_frames={(it + 1) * 16}"])
    assert r.returncode == 0, r.stderr[-2000:]
    assert f"resuming {run_dir} at iteration {it}" in r.stdout
    assert ckpt_io.load(ck_path)["iteration"] == it + 1
    iters = [i for i, _ in read_scalars(run_dir)["frames"]]
    assert iters == list(range(1, it + 2))  # rows logged after the last checkpoint were dropped, then resumed
    assert not list(run_dir.glob(".checkpoint.pt.*.tmp"))


def test_stop_request_marks_the_first_signal_and_gives_the_second_back():
    """Ctrl-C once: marked, not raised; the handler is back at once, so a second Ctrl-C interrupts. Python's own
    Ctrl-C handler is put in first: a suite started in the background (`make test &`) inherits SIGINT ignored, and
    then the second Ctrl-C is rightly ignored too. The signals are raised in this thread, so each handler runs
    before the next line."""
    from spikingsoft.training.stop import StopRequest

    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with StopRequest() as stop:
            assert not stop.requested
            signal.raise_signal(signal.SIGINT)
            assert stop.signum == signal.SIGINT and signal.getsignal(signal.SIGINT) is signal.default_int_handler
            with pytest.raises(KeyboardInterrupt):
                signal.raise_signal(signal.SIGINT)
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
    finally:
        signal.signal(signal.SIGINT, inherited)


@pytest.mark.parametrize("recipe, sig", [("torchrl", signal.SIGTERM), ("sb3", signal.SIGTERM),
                                         ("sb3", signal.SIGINT)])
def test_sigterm_ends_the_iteration_with_a_checkpoint_and_resume_continues(tmp_path, recipe, sig):
    """SIGTERM (a scheduler's pre-emption, `kill`) or Ctrl-C, to either trainer: the iteration in progress
    finishes and is checkpointed, though the periodic checkpoint is far off; the exit status says which signal;
    resume continues from that iteration."""
    if recipe == "sb3":
        pytest.importorskip("stable_baselines3")
    run_dir = tmp_path / "run"
    small = SMALL if recipe == "torchrl" else SMALL_SB3
    proc = subprocess.Popen([sys.executable, "train.py", *small, "ppo.total_frames=100000",
                             "ppo.checkpoint_every=1000", f"hydra.run.dir={run_dir}"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    frames_csv = run_dir / "logs" / "csv" / "scalars" / "frames.csv"
    deadline = time.time() + 300
    while time.time() < deadline and not (frames_csv.exists() and len(frames_csv.read_text().splitlines()) >= 2):
        time.sleep(0.2)
    assert not (run_dir / "checkpoint.pt").exists()  # no periodic checkpoint yet: the stop must write one
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + sig, err[-2000:]
    ck = ckpt_io.load(run_dir / "checkpoint.pt")
    it = ck["iteration"]
    assert it >= 2 and ck["frames"] == it * 16
    assert [i for i, _ in read_scalars(run_dir)["frames"]] == list(range(1, it + 1))
    assert f"stopped by {sig.name} at {it * 16} frames (iteration {it}), checkpoint written; continue with: " \
           f"python train.py resume={run_dir}" in out
    assert "Traceback" not in err
    r = run_train([f"resume={run_dir}", f"ppo.total_frames={(it + 1) * 16}"])
    assert r.returncode == 0, r.stderr[-2000:]
    assert f"resuming {run_dir} at iteration {it}" in r.stdout and "stopped by" not in r.stdout
    assert ckpt_io.load(run_dir / "checkpoint.pt")["iteration"] == it + 1


def test_resume_with_another_snake_is_refused_in_one_sentence(tmp_path):
    t = Trainer(tiny_cfg(total=16), tmp_path)
    t.train(progress=False)
    r = run_train([f"resume={tmp_path}", "snake=5x3"], timeout=120)
    assert r.returncode != 0
    assert "Traceback" not in r.stderr
    assert "was trained with controller=dts snake=3x3, but this run asks for snake=5x3" in r.stderr
    r = run_train([f"resume={tmp_path}", "num_envs=8", "controller.c_q=2", "snake.length=3"],
                  timeout=120)
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert ("so controller.c_q=2, num_envs=8, snake.length=3 would be ignored; a resume accepts only "
            "resume, ppo.total_frames, ppo.lr, threads") in r.stderr


def test_joblib_multirun_two_jobs(tmp_path):
    r = run_train(["-m", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", "seed=0,1", *SMALL,
                   "ppo.total_frames=16", f"hydra.sweep.dir={tmp_path}"])
    assert r.returncode == 0, r.stderr[-3000:]
    runs = sorted(p.name for p in tmp_path.iterdir() if p.is_dir() and not p.name.startswith("."))
    assert runs == ["0_dts_3x3_seed0", "1_dts_3x3_seed1"]
    for name in runs:
        assert ckpt_io.load(tmp_path / name)["frames"] == 16
