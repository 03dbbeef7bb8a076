"""Evaluation metrics, tables, the evaluate.py command and the Rerun recordings it writes."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from spikingsoft.config import build_task
from spikingsoft.evaluation import Episodes, aggregate, evaluation_targets, protocol_config, run_episodes, table
from snake_shapes import mid_step_touch
from spikingsoft.training.ppo import Trainer

ROOT = Path(__file__).resolve().parent.parent


def torque_task(num_envs, time_limit=1.0, limit=0.1):
    return build_task({"controller": {"name": "torque", "torque_limit": limit}, "snake": {},
                       "env": {"compile": False, "time_limit": time_limit}, "num_envs": num_envs,
                       "dtype": "float64"})


def test_protocol_config_plays_a_run_as_evaluate_py_does():
    """A run trained with a shorter limit and the torch kernel is evaluated at 50 s on evaluate.py's physics, with
    the evaluation's env overrides on top and everything else as trained."""
    run = {"controller": {"name": "dts"}, "snake": {"segments": 3}, "device": "cuda", "seed": 4,
           "env": {"time_limit": 15.0, "compile": False, "kernel": "torch", "success_radius": 0.25, "control_hz": 2.0}}
    cfg = protocol_config(run, 50.0, {"success_radius": 0.5})
    assert cfg["env"] == {"time_limit": 50.0, "compile": True, "kernel": "auto", "success_radius": 0.5,
                          "control_hz": 2.0}
    assert cfg["device"] == "cpu" and cfg["controller"] == run["controller"] and cfg["seed"] == 4
    assert run["env"]["time_limit"] == 15.0, "the run's config is not changed"
    assert protocol_config(run, 30.0, device="cuda", compile=False, kernel="fused")["env"] == {
        **run["env"], "time_limit": 30.0, "kernel": "fused"}


def test_metrics_of_hand_made_episodes():
    e = Episodes(success=np.array([True, False, True, False]), game_time=np.array([10.0, 50.0, 20.0, 50.0]),
                 total_reward=np.array([100.0, -300.0, 50.0, -5100.0]), silence=np.array([0.5, 0.25, 0.0, 0.25]),
                 destroyed=np.array([False, False, False, True]))
    m = e.metrics()
    assert m["success_rate"] == 0.5 and m["destruction_rate"] == 0.25
    assert m["game_time_mean"] == 32.5 and m["game_time_std"] == pytest.approx(np.std([10, 50, 20, 50]))
    assert m["total_reward_mean"] == pytest.approx(-1312.5) and m["silence_rate"] == 0.25
    assert "work_mean" not in m  # no effort figures given


def test_work_is_averaged_over_the_episodes_not_destroyed():
    """A destroyed episode's work is NaN (its rod may have spun at absurd rates before the check tripped): the
    mean and std are over the others, and a row whose every episode was destroyed shows '-'."""
    kw = dict(success=np.array([True, False, False]), game_time=np.array([10.0, 50.0, 50.0]),
              total_reward=np.zeros(3), silence=np.zeros(3), destroyed=np.array([False, True, False]),
              torque_mean=np.array([0.1, 0.1, 0.05]))
    m = Episodes(**kw, work=np.array([4.0, np.nan, 8.0])).metrics()
    assert m["work_mean"] == 6.0 and m["work_std"] == 2.0 and m["torque_mean"] == pytest.approx(0.25 / 3)
    gone = Episodes(**{**kw, "destroyed": np.ones(3, dtype=bool)}, work=np.full(3, np.nan)).metrics()
    assert np.isnan(gone["work_mean"])
    row = table([("Random action", gone)], "Algorithm").splitlines()[2]
    assert row.endswith("| 0.0833 ± 0.0236 | - | - |")


def test_aggregate_and_table_layout():
    a = {"success_rate": 0.8, "game_time_mean": 20.0, "total_reward_mean": -800.0, "silence_rate": 0.3,
         "destruction_rate": 0.0}
    b = {"success_rate": 0.9, "game_time_mean": 18.0, "total_reward_mean": -900.0, "silence_rate": 0.2,
         "destruction_rate": 0.1}
    agg = aggregate([a, b])
    assert agg["seeds"] == 2 and agg["success_rate"] == pytest.approx(0.85)
    assert agg["success_rate_seed_std"] == pytest.approx(0.05)
    md = table([("SpikingSoft controller with PPO", agg)], "Algorithm")
    assert md.splitlines()[0] == "| Algorithm | Success Rate ↑ | Game Time (s) ↓ | Total Reward ↑ | Silence Rate ↑ |"
    assert md.splitlines()[2] == ("| SpikingSoft controller with PPO | 85.00% ± 5.00% | 19.00 ± 1.00 | "
                                  "-850.00 ± 50.00 | 25.00% ± 5.00% |")
    # with the effort figures: three more columns, '-' where a row has none (an evaluation from before them)
    a.update(torque_mean=0.07, work_mean=10.0, spikes_mean=70000.0)
    b.update(torque_mean=0.08, work_mean=12.0, spikes_mean=80000.0)
    before = {k: v for k, v in a.items() if k not in ("torque_mean", "work_mean", "spikes_mean")}
    assert "torque_mean" not in aggregate([before, b])  # a seed evaluated before the effort figures: none for the row
    agg2 = aggregate([a, b])
    md = table([("SpikingSoft controller with PPO", agg2), ("Random action", agg)], "Algorithm").splitlines()
    assert md[0].endswith("| Silence Rate ↑ | Mean \\|Γ\\| (N·m) | Work (J) | Spikes |")
    assert md[2].endswith("| 25.00% ± 5.00% | 0.0750 ± 0.0050 | 11.000 ± 1.000 | 75000 ± 5000 |")
    assert md[3].endswith("| 25.00% ± 5.00% | - | - | - |")


def test_episode_metrics_on_scripted_episodes():
    """Three envs with known outcomes: touched mid-step, destroyed, silent until the limit."""
    task = torque_task(3, time_limit=1.0, limit=50.0)
    gamma = torch.tensor([0.1, -0.1, 0.1], dtype=torch.float64)
    touch_target, heads, k_star = mid_step_touch(task, gamma)
    far = torch.tensor([9.0, 0.0], dtype=torch.float64)
    targets = torch.stack((touch_target, far, far), dim=1)
    actions = torch.stack((gamma, torch.tensor([50.0, -50.0, 50.0], dtype=torch.float64), torch.zeros(3,
                                                                                                     dtype=torch.float64)))
    eps = run_episodes(task, lambda obs: actions, targets)
    assert eps.success.tolist() == [True, False, False]
    assert eps.destroyed.tolist() == [False, True, False]
    assert eps.game_time[0] == pytest.approx(k_star * 1e-3) and eps.game_time[1:].tolist() == [1.0, 1.0]
    assert eps.silence[2] == 1.0 and eps.silence[0] == 0.0  # zero torque everywhere / never zero
    assert eps.torque_mean[0] == pytest.approx(0.1, rel=1e-12) and eps.torque_mean[2] == 0.0  # |Γ| by hand
    assert eps.work[0] > 0 and eps.work[2] == 0.0 and eps.spikes is None  # the torque controller does not spike
    assert np.isnan(eps.work[1])  # a destroyed episode's work is undefined
    assert eps.metrics()["work_mean"] == pytest.approx(eps.work[0] / 2, rel=1e-12)  # over the two not destroyed
    assert eps.total_reward[1] < -5000
    # the idle snake lies still: two steps of -l² with l = 9
    assert eps.total_reward[2] == pytest.approx(-2 * 81.0, rel=1e-6)
    # closest approach: the touch for the success, the still snake's constant 9 m
    assert eps.closest[0] == pytest.approx((heads[k_star] - touch_target).norm().item(), abs=1e-12)
    assert eps.closest[0] < 0.25
    assert eps.closest[2] == pytest.approx(9.0, rel=1e-9)


def test_evaluation_targets_are_fixed_and_fill_the_disk():
    a, b = evaluation_targets(1000, 2024), evaluation_targets(1000, 2024)
    assert torch.equal(a, b) and not torch.equal(a, evaluation_targets(1000, 7))
    r = (a - torch.tensor([[4.0], [0.0]], dtype=torch.float64)).norm(dim=0)
    assert r.max() <= 8.0 and 0.2 < (r < 4).double().mean() < 0.3


def evaluate(args, timeout=300):
    return subprocess.run([sys.executable, "evaluate.py", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


FAST = ["env.compile=false", "env.control_hz=20", "env.time_limit=0.3", "threads=1"]


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("run")
    cfg = {"controller": {"name": "dts"}, "snake": {"segments": 3, "nodes": 3},
           "env": {"compile": False, "control_hz": 20.0},
           "ppo": {"total_frames": 16, "steps_per_env": 4, "time_limit": 0.3, "epochs": 1, "minibatch_size": 8},
           "num_envs": 4, "dtype": "float32", "seed": 0}
    Trainer(cfg, d).train(progress=False)
    return d


def test_checkpoints_of_one_seed_get_a_row_each_not_a_mean(trained_run, tmp_path):
    """A run's snapshots evaluated together are not training seeds: one row per checkpoint, no "± across seeds"."""
    out = tmp_path / "eval"
    r = evaluate([f"checkpoint=[{trained_run},{trained_run / 'checkpoint.pt'}]", "episodes=2", "batch=2", *FAST,
                  f"hydra.run.dir={out}"])
    assert r.returncode == 0, r.stderr[-3000:]
    m = json.loads((out / "metrics.json").read_text())
    assert [row["row"] for row in m["table"]] == ["SpikingSoft controller with PPO (seed 0, 1.60e+01 frames)"] * 2
    assert all("seeds" not in row["metrics"] for row in m["table"])


def test_settings_a_checkpoint_fixes_are_refused_and_env_settings_apply(trained_run, tmp_path):
    """controller.*, seed= cannot change a trained policy and snake= must match it: one sentence each. An env setting
    applies on top of the checkpoint's own env and is recorded: with a 100 m success radius every head touches at
    the first substep."""
    r = evaluate([f"checkpoint={trained_run}", "snake=5x3", "controller.c_q=3", "episodes=2", *FAST,
                  f"hydra.run.dir={tmp_path / 'no'}"])
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines()[-1] == (
        "error: each checkpoint plays with the controller, snake and recipe it was trained with, so "
        "controller.c_q=3 would be ignored; drop it (random actions on a configured controller and "
        "snake: policy=random without checkpoint).")
    r = evaluate([f"checkpoint={trained_run}", "snake=5x3", "episodes=2", *FAST, f"hydra.run.dir={tmp_path / 'no'}"])
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines()[-1] == (
        f"error: checkpoint '{trained_run / 'checkpoint.pt'}' was trained with controller=dts snake=3x3, but this "
        "run asks for snake=5x3; use a matching checkpoint or drop the override.")
    assert not (tmp_path / "no" / "metrics.json").exists()
    out = tmp_path / "wide"  # naming the checkpoint's own controller and snake is accepted
    r = evaluate([f"checkpoint={trained_run}", "controller=dts", "snake=3x3", "env.success_radius=100", "episodes=3",
                  "batch=3", *FAST, f"hydra.run.dir={out}"])
    assert r.returncode == 0, r.stderr[-3000:]
    run = json.loads((out / "metrics.json").read_text())["runs"][0]
    assert run["env_overrides"] == {"success_radius": 100.0, "control_hz": 20.0, "time_limit": 0.3,
                                    "compile": False}
    assert run["metrics"]["success_rate"] == 1.0 and run["metrics"]["game_time_mean"] == pytest.approx(1e-3)


def test_evaluate_checkpoint_writes_table_metrics_and_recording(trained_run, tmp_path):
    out = tmp_path / "eval"
    r = evaluate([f"checkpoint={trained_run}", "episodes=3", "batch=2", "record=2", *FAST, f"hydra.run.dir={out}"])
    assert r.returncode == 0, r.stderr[-3000:]
    assert "| SpikingSoft controller with PPO |" in r.stdout
    m = json.loads((out / "metrics.json").read_text())
    assert m["runs"][0]["metrics"]["episodes"] == 3 and m["runs"][0]["controller"] == "dts"
    assert m["runs"][0]["frames"] == torch.load(trained_run / "checkpoint.pt", weights_only=False)["frames"] == 16
    from spikingsoft.fused.build import ARITHMETIC  # the arithmetic the episodes were played with, for replays

    assert m["runs"][0]["physics"] == f"fused-{ARITHMETIC}"
    assert (out / "table.md").read_text().startswith("| Algorithm |")
    rows = (out / "episodes_dts_3x3_seed0.csv").read_text().splitlines()
    assert len(rows) == 4 and rows[0].endswith(",destroyed,closest,torque_mean,work,spikes")
    header = rows[0].split(",")
    episodes = [dict(zip(header, row.split(","))) for row in rows[1:]]
    for e in episodes:  # dts: every non-zero torque is a spike of C_t = 0.1 N·m
        assert float(e["torque_mean"]) == pytest.approx(0.1 * (1 - float(e["silence"])), rel=1e-5)
        # 0.3 s of 1 ms substeps on 3 segments: 900 pairs, the non-silent ones spikes; torques do work, silence none
        assert int(e["spikes"]) == round(900 * (1 - float(e["silence"])))
        assert (float(e["work"]) > 0) == (int(e["spikes"]) > 0)
    assert any(int(e["spikes"]) > 0 for e in episodes)
    run_m = m["runs"][0]["metrics"]
    assert {"torque_mean", "torque_std", "work_mean", "work_std", "spikes_mean", "spikes_std"} <= set(run_m)
    assert (out / "table.md").read_text().splitlines()[0].endswith("| Mean \\|Γ\\| (N·m) | Work (J) | Spikes |")
    # the recordings: one file per recorded episode, whole episodes in columns
    from rerun.chunk import RrdReader

    files = [out / f"recording_dts_3x3_seed0_episode_0000{i}.rrd" for i in (0, 1)]
    assert m["runs"][0]["recordings"] == [str(f) for f in files]
    assert sorted(out.glob("*.rrd")) == files and not list(out.glob(".*.tmp"))
    assert f"recordings: {out}/recording_dts_3x3_seed0_episode_*.rrd  (2 file(s)" in r.stdout
    assert [s.recording_id for s in RrdReader(files[1]).recordings()] == ["dts_3x3_seed0_episode_00001"]
    rrd = RrdReader(files[0])
    recs = rrd.recordings()
    assert [s.recording_id for s in recs] == ["dts_3x3_seed0_episode_00000"]
    assert rrd.blueprints()
    store = rrd.store(store=recs[0])
    paths = set(store.schema().entity_paths())
    assert {"/world/snake/body", "/world/snake/nodes", "/world/snake/head_path", "/world/target",
            "/signals/membrane", "/signals/u_n", "/signals/u_p", "/signals/spikes", "/signals/torque",
            "/signals/head_distance", "/signals/reward"} <= paths
    counts = {}
    for ch in store.stream().to_chunks():
        if not ch.is_static:
            counts[ch.entity_path] = counts.get(ch.entity_path, 0) + ch.num_rows
    # 0.3 s at 20 Hz = 6 steps of 50 substeps unless the episode ended earlier (its game time, in the episodes CSV)
    steps = counts["/signals/reward"]
    header = rows[0].split(",")
    first = dict(zip(header, rows[1].split(",")))
    assert steps == math.ceil(round(float(first["game_time"]) / 0.05, 6))
    assert counts["/signals/membrane"] == steps * 5 == counts["/signals/torque"]  # record_signals_every = 10
    assert counts["/world/snake/body"] == steps * 5  # record_every = 10 substeps


def test_sampled_policy_is_reproducible_and_differs_from_the_deterministic_one(trained_run):
    from spikingsoft.evaluation import checkpoint_policy
    from spikingsoft.training import checkpoint as ckpt_io

    ck = ckpt_io.load(trained_run)
    task = build_task(ck["config"], num_envs=64)
    obs = task.observation()
    det = checkpoint_policy(task, ck)(obs)
    torch.manual_seed(3)
    a = checkpoint_policy(task, ck, sample=True)(obs)
    torch.manual_seed(3)
    b = checkpoint_policy(task, ck, sample=True)(obs)
    assert torch.equal(a, b) and torch.equal(det, checkpoint_policy(task, ck)(obs))
    # draws of the Gaussian around its mean (unbounded: the controller clips them), at the policy's own std
    scale = [v for k, v in ck["actor"].items() if k.endswith("state_independent_scale")][0].exp()
    z = (a - det) / scale
    assert abs(float(z.std()) - 1.0) < 0.15 and abs(float(z.mean())) < 0.2, (z.mean(), z.std())


def test_sampled_evaluation_is_labelled(trained_run, tmp_path):
    r = evaluate([f"checkpoint={trained_run}", "policy=sampled", "episodes=2", *FAST, f"hydra.run.dir={tmp_path}"])
    assert r.returncode == 0, r.stderr[-3000:]
    assert "| SpikingSoft controller with PPO (sampled actions) |" in r.stdout
    assert (tmp_path / "episodes_dts_3x3_seed0_sampled.csv").is_file()


def test_torque_at_another_bound_is_a_row_and_a_label_of_its_own(tmp_path):
    """Vanilla torque at the paper's ±50 beside the default ±0.1, evaluated together: two rows, two episode files,
    not one mean of "seeds" that share seed 0 (nor one file written over the other)."""
    from spikingsoft.training import checkpoint as ckpt_io

    cfg = {"controller": {"name": "torque"}, "snake": {"segments": 3, "nodes": 3},
           "env": {"compile": False, "control_hz": 20.0},
           "ppo": {"total_frames": 8, "steps_per_env": 2, "time_limit": 0.3, "epochs": 1, "minibatch_size": 8},
           "num_envs": 4, "dtype": "float32", "seed": 0}
    Trainer(cfg, tmp_path / "small").train(progress=False)
    ck = ckpt_io.load(tmp_path / "small")
    ck["config"]["controller"]["torque_limit"] = 50.0  # the same network, at the paper's bound
    (tmp_path / "large").mkdir()
    torch.save(ck, tmp_path / "large" / "checkpoint.pt")
    out = tmp_path / "eval"
    r = evaluate([f"checkpoint=[{tmp_path / 'small'},{tmp_path / 'large'}]", "episodes=2", *FAST,
                  f"hydra.run.dir={out}"])
    assert r.returncode == 0, r.stderr[-3000:]
    m = json.loads((out / "metrics.json").read_text())
    assert [row["row"] for row in m["table"]] == ["Vanilla with PPO", "Vanilla with PPO (torque_limit=50)"]
    assert [run["label"] for run in m["runs"]] == ["torque_3x3_seed0", "torque50_3x3_seed0"]
    assert [run["method"] for run in m["runs"]] == ["torque", "torque50"]
    assert (out / "episodes_torque_3x3_seed0.csv").is_file() and (out / "episodes_torque50_3x3_seed0.csv").is_file()
    from spikingsoft.paper import compare

    md = compare("table1", [out / "metrics.json"]).splitlines()
    i = next(i for i, line in enumerate(md) if line.startswith("| Vanilla with PPO | paper |"))
    assert md[i + 1].startswith("| | **ours** | 1 |") and md[i + 2].startswith("| (torque_limit=50) | **ours** | 1 |")


def test_random_policy_without_checkpoint(tmp_path):
    r = evaluate(["policy=random", "controller=cpg", "episodes=2", *FAST, f"hydra.run.dir={tmp_path}"])
    assert r.returncode == 0, r.stderr[-3000:]
    assert "| Random action |" in r.stdout
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["runs"][0]["policy"] == "random" and m["runs"][0]["controller"] == "cpg"


@pytest.mark.parametrize(
    "args,needle",
    [(["checkpoint=/nonexistent/run"], "no checkpoint at '/nonexistent/run'"),
     (["policy=random", "episodes=0"], "episodes=0 is not valid"),
     (["policy=random", "episodes=2", "record=3"], "record=3 is not valid: it must lie between 0 and episodes=2"),
     (["policy=random", "hydra.run.dir=/proc/spikingsoft_eval"], "cannot be written"),
     ([], "checkpoint is missing"),
     (["policy=best"], "policy='best' is not valid; accepted: trained, sampled, random.")],
)
def test_evaluate_errors_are_one_sentence(args, needle):
    r = evaluate(args)
    assert r.returncode != 0
    assert needle in r.stderr and "Traceback" not in r.stderr, r.stderr[-2000:]


def test_unreadable_checkpoint(tmp_path):
    (tmp_path / "checkpoint.pt").write_text("garbage")
    r = evaluate([f"checkpoint={tmp_path}"])
    assert r.returncode != 0 and "cannot be read" in r.stderr and "Traceback" not in r.stderr
