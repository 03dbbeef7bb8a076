"""Many seeds as one batched computation: K runs of one configuration trained together in one process
(`training.ppo.Trainer` with K configs, `hydra/launcher=batched`), each an ordinary run folder."""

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
from small_runs import SMALL
from test_training import tiny_cfg

ROOT = Path(__file__).resolve().parent.parent
BATCHED = ["-m", "hydra/launcher=batched"]


def run(args, timeout=300, **kw) -> subprocess.CompletedProcess:
    env = {**os.environ, "HYDRA_FULL_ERROR": "0"}
    return subprocess.run([sys.executable, "train.py", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout, env=env, **kw)


def f64(seed: int, total: int = 32) -> dict:
    cfg = {**tiny_cfg(seed=seed, total=total), "dtype": "float64"}
    cfg["ppo"] = {**cfg["ppo"], "compile": False}
    return cfg


def tensors(state: dict) -> dict:
    """A checkpoint's tensors by dotted key (floating point ones)."""
    out = {}
    for part in ("actor", "critic"):
        out.update({f"{part}.{k}": v for k, v in state[part].items() if v.is_floating_point()})
    for k, v in state["optimizer"]["state"][0].items():
        out[f"adam.{k}"] = v.to(torch.float64)
    return out


def test_run_k_of_a_batch_is_the_single_run_of_seed_k(tmp_path):
    """Batching changes arithmetic only: a batch of seeds 0 and 1 (float64, eager) gives, after its first update,
    each run what a single run of that seed gives: the same targets and action noise (its own generators), the same
    rollout, GAE, minibatch order and update, its own normalisers and Adam; the logged metrics alike."""
    singles = []
    for seed in (0, 1):
        Trainer(f64(seed), tmp_path / f"single{seed}").train(progress=False, stop_at=16)  # lr: half of ppo.lr
        singles.append(ckpt_io.load(tmp_path / f"single{seed}"))
    b = Trainer([f64(0), f64(1)], [tmp_path / "b0", tmp_path / "b1"])
    assert b.task.num_envs == 8 and len(b.task.generators) == 2 and b.theta.shape[0] == 2
    b.train(progress=False, stop_at=16)
    fresh = Trainer(f64(1), tmp_path / "fresh").state()
    for seed in (0, 1):
        ck = ckpt_io.load(tmp_path / f"b{seed}")
        assert ck["config"]["seed"] == seed and ck["frames"] == 16 and ck["iteration"] == 1
        ours, theirs = tensors(ck), tensors(singles[seed])
        assert ours.keys() == theirs.keys()
        for k in ours:
            torch.testing.assert_close(ours[k], theirs[k], rtol=0, atol=1e-12, msg=k)
        assert torch.equal(ck["rng"]["torch"], singles[seed]["rng"]["torch"])  # the same draws, in the same order
        assert torch.equal(ck["rng"]["task"], singles[seed]["rng"]["task"])
        a, s = read_scalars(tmp_path / f"b{seed}"), read_scalars(tmp_path / f"single{seed}")
        for key in ("step_reward", "loss_objective", "loss_critic", "kl_approx"):
            assert [v for _, v in a[key]] == pytest.approx([v for _, v in s[key]], rel=1e-9), key
    # the two seeds are different runs, and both moved from their initial networks
    w = "module.0.module.0.net.1.0.weight"
    assert not torch.equal(singles[0]["actor"][w], singles[1]["actor"][w])
    assert not torch.equal(ckpt_io.load(tmp_path / "b1")["actor"][w], fresh["actor"][w])


def test_the_stacked_update_makes_no_host_sync(tmp_path, monkeypatch):
    """No .item(), .tolist() or bool() of a tensor inside a batch's gradient steps (on a GPU each is a sync per
    step); every tensor they write stays on the parameters' device and dtype."""
    t = Trainer([tiny_cfg(seed=0), tiny_cfg(seed=1)], [tmp_path / "a", tmp_path / "b"])
    g = torch.Generator().manual_seed(0)
    mb = (torch.randn(2, 2, 8, 23, generator=g), torch.randn(2, 2, 8, 6, generator=g),
          torch.randn(2, 2, 8, generator=g) - 8, torch.randn(2, 2, 8, 1, generator=g), torch.randn(2, 2, 8, 1, generator=g))

    def sync(*a, **k):
        raise AssertionError("a host sync in the stacked step")

    for name in ("item", "tolist", "__bool__", "cpu", "numpy"):
        monkeypatch.setattr(torch.Tensor, name, sync)
    parts = t.sgd_step.steps(*mb)
    monkeypatch.undo()
    assert parts.shape == (2, 2, len(t.logged_keys))
    for x in (t.theta, t.sgd_step.exp_avg, t.sgd_step.exp_avg_sq, parts):
        assert x.device == t.theta.device and x.dtype == torch.float32
    assert t.sgd_step.step_t.tolist() == [2.0, 2.0]


def test_runs_of_a_batch_must_share_their_config(tmp_path):
    other = tiny_cfg(seed=1)
    other["ppo"] = {**other["ppo"], "epochs": 3}
    with pytest.raises(ConfigError, match=r"runs of one batch differ only in seed and ppo.lr, but ppo.epochs is 2 in "
                                          r"one and 3 in another; train them as separate batches."):
        Trainer([tiny_cfg(seed=0), other], [tmp_path / "a", tmp_path / "b"])
    with pytest.raises(ConfigError, match="two runs of one batch would write into one run folder"):
        Trainer([tiny_cfg(seed=0), tiny_cfg(seed=1)], [tmp_path / "a", tmp_path / "a"])


def test_a_sweep_trains_as_one_batch_into_ordinary_run_folders(tmp_path):
    """`-m hydra/launcher=batched seed=0,1 ppo.lr=...`: one process, one batch of four runs (two seeds x two learning
    rates), four run folders whose policies play and which train.py resumes alone; a bad value in one run is refused
    before any trains."""
    sweep = tmp_path / "sweep"
    r = run([*BATCHED, "seed=0,1", "ppo.lr=3e-4,1e-3", *SMALL, "ppo.total_frames=32", "ppo.checkpoint_every=1",
             f"hydra.sweep.dir={sweep}"])
    assert r.returncode == 0, r.stderr[-3000:]
    assert "batched launcher: 4 jobs in 1 batch(es)" in r.stdout + r.stderr
    runs = sorted(p for p in sweep.iterdir() if p.is_dir() and not p.name.startswith("."))
    assert [p.name for p in runs] == ["0_dts_3x3_seed0", "1_dts_3x3_seed0", "2_dts_3x3_seed1", "3_dts_3x3_seed1"]
    cks = [ckpt_io.load(p) for p in runs]
    assert [(c["config"]["seed"], c["config"]["ppo"]["lr"], c["frames"]) for c in cks] == \
        [(0, 3e-4, 32), (0, 1e-3, 32), (1, 3e-4, 32), (1, 1e-3, 32)]
    # the linear schedule, each run from its own lr: half of it after the first of two iterations
    assert [read_scalars(p)["lr"][0][1] for p in runs] == pytest.approx([1.5e-4, 5e-4, 1.5e-4, 5e-4])
    for p in runs:
        assert (p / "training_curves.png").is_file() and (p / ".hydra" / "config.yaml").is_file()
        assert [i for i, _ in read_scalars(p)["frames"]] == [1, 2]
    # one run alone: resumed (its own seed) and evaluated
    r = run([f"resume={runs[2]}", "ppo.total_frames=48"])
    assert r.returncode == 0 and f"resuming {runs[2]} at iteration 2" in r.stdout, r.stderr[-2000:]
    assert ckpt_io.load(runs[2])["frames"] == 48
    from spikingsoft.pretrained import load_policy  # what evaluate.py and the adapters play

    act = load_policy(runs[1])
    assert act.config["seed"] == 0 and act.config["ppo"]["lr"] == 1e-3
    assert act(torch.zeros(3, 23)).shape == (3, 6)
    # the batch again: its runs are at 32 and 48 frames now, so they continue one by one
    r = run([*BATCHED, f"resume={','.join(map(str, runs))}", "ppo.total_frames=64"])
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert "the runs of a batch continue together from one iteration, but their checkpoints are at 32 frames, " \
           "48 frames; resume them one by one." in r.stderr
    # a bad value in one run of a batch: refused before any run trains
    bad = tmp_path / "bad"
    r = run([*BATCHED, "ppo.lr=3e-4,-1", *SMALL, "ppo.total_frames=32", f"hydra.sweep.dir={bad}"])
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines()[-1] == "error: ppo.lr=-1 is not valid: it must be positive."
    assert not list(bad.rglob("checkpoint.pt"))


def test_sigterm_mid_batch_leaves_every_run_resumable(tmp_path):
    sweep = tmp_path / "sweep"
    proc = subprocess.Popen([sys.executable, "train.py", *BATCHED, "seed=0,1", *SMALL, "ppo.total_frames=100000",
                             "ppo.checkpoint_every=1000", f"hydra.sweep.dir={sweep}"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    frames_csv = sweep / "1_dts_3x3_seed1" / "logs" / "csv" / "scalars" / "frames.csv"
    deadline = time.time() + 300
    while time.time() < deadline and not (frames_csv.exists() and len(frames_csv.read_text().splitlines()) >= 2):
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM, err[-2000:]
    runs = [sweep / "0_dts_3x3_seed0", sweep / "1_dts_3x3_seed1"]
    its = {ckpt_io.load(p)["iteration"] for p in runs}
    assert len(its) == 1
    it = its.pop()
    assert f"checkpoints of all 2 runs written; continue with: python train.py -m hydra/launcher=batched " \
           f"resume={runs[0]},{runs[1]}" in out
    r = run([*BATCHED, f"resume={runs[0]},{runs[1]}", f"ppo.total_frames={(it + 1) * 16}"])
    assert r.returncode == 0, r.stderr[-2000:]
    assert [ckpt_io.load(p)["iteration"] for p in runs] == [it + 1, it + 1]
    for p in runs:
        assert [i for i, _ in read_scalars(p)["frames"]] == list(range(1, it + 2))


def test_a_full_disk_mid_batch_names_every_runs_last_checkpoint(tmp_path):
    from test_disk_full import FILL

    sweep = tmp_path / "sweep"
    env = {**os.environ, "HYDRA_FULL_ERROR": "0", "FAIL_AFTER": "3"}  # iteration 2: run 0's written, run 1's fails
    r = subprocess.run([sys.executable, str(FILL), "train.py", *BATCHED, "seed=0,1", *SMALL, "ppo.total_frames=48",
                        "ppo.checkpoint_every=1", f"hydra.sweep.dir={sweep}"], cwd=ROOT, capture_output=True, text=True,
                       timeout=300, env=env)
    a, b = sweep / "0_dts_3x3_seed0", sweep / "1_dts_3x3_seed1"
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr[-2000:]
    assert r.stderr.strip().splitlines()[-1] == (
        f"error: could not write {b / 'checkpoint.pt'}: the disk is full (No space left on device); the runs' last "
        f"intact checkpoints are: {a / 'checkpoint.pt'} (32 frames), {b / 'checkpoint.pt'} (16 frames): free space, "
        "then continue each with: python train.py resume=<its folder> (or bring them to one frame count first)")
    assert not [p for p in sweep.rglob("*") if p.name.endswith(".tmp")]
    r = run([f"resume={b}", "ppo.total_frames=32"])  # each resumable alone
    assert r.returncode == 0, r.stderr[-2000:]
    r = run([*BATCHED, f"resume={a},{b}", "ppo.total_frames=48"])  # then together again
    assert r.returncode == 0, r.stderr[-2000:]
    assert [ckpt_io.load(p)["frames"] for p in (a, b)] == [48, 48]


def test_the_batchs_policy_draws_each_runs_actions_as_its_own_actor_would(tmp_path):
    """The collector's policy of a batch: run k's block gets run k's actor's loc and scale, actions drawn with run
    k's own noise, and the log-probability TorchRL's IndependentNormal gives them; deterministic play is the mean."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type
    from torchrl.modules import IndependentNormal

    t = Trainer([tiny_cfg(seed=0), tiny_cfg(seed=1)], [tmp_path / "a", tmp_path / "b"])
    obs = torch.randn(8, t.task.obs_dim, generator=torch.Generator().manual_seed(2)) * 3
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        out = t.policy(observation=obs)
    loc, scale, action, log_prob = out
    for k, r in enumerate(t.runs):
        rows = slice(4 * k, 4 * k + 4)
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            own = r.actor(observation=obs[rows])
        torch.testing.assert_close(loc[rows], own[0], rtol=1e-6, atol=1e-6)
        torch.testing.assert_close(scale[rows], own[1])
        torch.testing.assert_close(log_prob[rows], IndependentNormal(own[0], own[1]).log_prob(action[rows]),
                                   rtol=1e-5, atol=1e-5)
    assert not torch.allclose(action, loc)  # drawn, not the mean
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        assert torch.equal(t.policy(observation=obs)[2], loc)
    # after a gradient step, with no normaliser statistics changed, the policy acts with the new parameters (their
    # stack is kept between env steps; a write into the trainer's stacked parameters renews it)
    g = torch.Generator().manual_seed(4)
    t.sgd_step.steps(torch.randn(2, 2, 8, 23, generator=g), torch.randn(2, 2, 8, 6, generator=g),
                     torch.randn(2, 2, 8, generator=g) - 8, torch.randn(2, 2, 8, 1, generator=g),
                     torch.randn(2, 2, 8, 1, generator=g))
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        stepped = t.policy(observation=obs)[0]
        own = torch.cat([r.actor(observation=obs[4 * k:4 * k + 4])[0] for k, r in enumerate(t.runs)])
        assert not torch.allclose(stepped, loc)
        torch.testing.assert_close(stepped, own, rtol=1e-6, atol=1e-6)
        values = t.values(obs.unflatten(0, (2, 4)))
        torch.testing.assert_close(values.flatten(0, 1), torch.cat(
            [r.critic(observation=obs[4 * k:4 * k + 4]) for k, r in enumerate(t.runs)]),
            rtol=1e-6, atol=1e-6)


def test_the_compiled_policy_draws_what_the_eager_one_draws(tmp_path):
    """ppo.compile compiles the batch's policy too (its K networks and the Gaussian's draw as one call): the same
    locs, scales and log-probabilities as the eager call to float32 round-off, from the same noise of each run's RNG."""
    import copy

    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from spikingsoft.training.blocks import StackedPolicy

    t = Trainer([tiny_cfg(seed=0), tiny_cfg(seed=1)], [tmp_path / "a", tmp_path / "b"])
    rngs = [copy.deepcopy(r.rng) for r in t.runs]
    compiled = StackedPolicy([r.policy for r in t.runs], rngs, compile=True)
    obs = torch.randn(8, t.task.obs_dim, generator=torch.Generator().manual_seed(3)) * 3
    for _ in range(2):  # the second call draws on from where each run's RNG stopped
        with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
            eager, fast = t.policy(observation=obs), compiled(observation=obs)
        for e, f in zip(eager, fast):
            torch.testing.assert_close(f, e, rtol=1e-5, atol=1e-5)
        assert not torch.equal(eager[2], eager[0])
    assert all(torch.equal(a.state[0], b.state[0]) for a, b in zip(rngs, [r.rng for r in t.runs]))


def test_the_batchs_advantages_are_torchrls_gae_with_each_runs_critic(tmp_path):
    """A batch computes GAE on its critics' values of the rollout made in one call (Trainer.values): the advantages
    and value targets TorchRL's GAE gives with run k's own critic as its value network (float64, to 1e-12)."""
    from tensordict import TensorDict

    t = Trainer([f64(0), f64(1)], [tmp_path / "a", tmp_path / "b"])
    n, T, D = t.num_envs, 5, t.task.obs_dim
    g = torch.Generator().manual_seed(4)
    rnd = lambda *shape: torch.randn(*shape, generator=g, dtype=torch.float64)
    done = torch.rand(2 * n, T, 1, generator=g) < 0.2
    data = TensorDict({"observation": rnd(2 * n, T, D) * 3,
                       "next": {"observation": rnd(2 * n, T, D) * 3, "reward": rnd(2 * n, T, 1), "done": done,
                                "terminated": done.clone()}}, batch_size=[2 * n, T])
    values = t._state_values(data)
    for k, r in enumerate(t.runs):
        block = data[k * n:(k + 1) * n]
        ref = r.gae(block.clone())
        ours = block.clone()
        ours.set("state_value", values[0][k])
        ours.set(("next", "state_value"), values[1][k])
        ours = r.advantage(ours)
        for key in ("advantage", "value_target", "state_value"):
            torch.testing.assert_close(ours[key], ref[key], rtol=0, atol=1e-12)
    assert not torch.allclose(values[0][0], values[0][1])  # each run its own critic
