"""Shipped policies (pretrained/) and the checkpoint -> policy loader used with the gymnasium adapter."""

import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

import spikingsoft.gym_env  # noqa: F401  (registers the id)
from spikingsoft.controllers import method_settings
from spikingsoft.gym_env import compose_config
from spikingsoft.errors import ConfigError
from spikingsoft.pretrained import PRETRAINED, load_policy, resolve, shipped
from spikingsoft.training import checkpoint as ckpt_io
from spikingsoft.training.ppo import Trainer

from replay import UNRECORDED, same_arithmetic

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("run")
    cfg = {"controller": {"name": "dts"}, "snake": {"segments": 3, "nodes": 3}, "env": {"compile": False},
           "ppo": {"total_frames": 16, "steps_per_env": 4, "time_limit": 1.0, "epochs": 1, "minibatch_size": 8,
                   "obs_norm": "whiten"},
           "num_envs": 4, "dtype": "float32", "seed": 0}
    trainer = Trainer(cfg, d)
    trainer.train(progress=False)
    return d, trainer


def test_loaded_policy_drives_the_gym_adapter(smoke_run):
    """A run's checkpoint, loaded as a policy, acts as the trained actor did (its whitening statistics and weights
    came through), on numpy and on torch observations alike."""
    from spikingsoft.evaluation import actor_policy

    run, trainer = smoke_run
    policy = load_policy(run)
    envs = gym.make_vec("SpikingSoft/Snake-v0", num_envs=3, env_params={"control_hz": 20.0, "time_limit": 0.2})
    obs, _ = envs.reset(seed=0)
    a = policy(obs)
    assert isinstance(a, np.ndarray) and a.shape == (3, 6) and a.dtype == np.float32
    assert envs.action_space.contains(a)
    trained = actor_policy(trainer.actor)(torch.as_tensor(obs))
    np.testing.assert_array_equal(a, trained.numpy())
    assert not np.allclose(a, a[:1])  # the observations, not only the biases, reach the action
    obs, rew, term, trunc, info = envs.step(a)
    assert rew.shape == (3,)
    t = policy(torch.as_tensor(obs))
    assert isinstance(t, torch.Tensor) and t.shape == (3, 6)
    np.testing.assert_array_equal(t.numpy(), policy(obs))
    with pytest.raises(ValueError, match=r"observations must be \(batch, 23\)"):
        policy(obs[:, :5])


def test_unknown_policy_name_is_one_sentence():
    with pytest.raises(ConfigError, match=r"no policy named 'nope_9x9': give a run folder, a checkpoint.pt or a "
                                          r"shipped name \("):
        resolve("nope_9x9")


INDEX = PRETRAINED / "index.json"
INDEX_MD = PRETRAINED / "INDEX.md"


def test_every_shipped_policy_is_indexed_and_small():
    names = shipped()
    assert names, "pretrained/ ships no policy"
    index = json.loads(INDEX.read_text())
    assert sorted(index) == names
    for name in names:
        assert (PRETRAINED / name / "checkpoint.pt").stat().st_size < 400_000
        entry = index[name]
        for key in ("controller", "snake", "length", "frames", "success", "command", "episodes"):
            assert key in entry, (name, key)
        cfg = ckpt_io.load(PRETRAINED / name)["config"]
        assert entry["length"] == cfg["snake"]["length"], "the index states the body length the policy was trained at"
        size_default = compose_config(entry["controller"], entry["snake"])["snake"]["length"]
        if cfg["snake"]["length"] != size_default:  # trained at another length than `snake=SIZE` gives: say which
            assert f"snake.length={float(cfg['snake']['length'])}" in entry["command"].split(), (name, entry["command"])
        if cfg["ppo"].get("trainer") == "sb3":  # trained by another recipe than the default: the command says which
            assert "ppo=sb3" in entry["command"].split(), (name, entry["command"])
        settings = method_settings(cfg["controller"])  # a method of its own (torque at ±50): index, table, command
        assert entry.get("method_settings", {}) == settings, name
        for k, v in settings.items():
            assert f"controller.{k}={v:g}" in entry["command"].split(), (name, entry["command"])
            assert f"| `{name}` | {entry['controller']} ({k}={v:g}) " in INDEX_MD.read_text(), name


@pytest.mark.parametrize("name", shipped())
def test_shipped_policy_evaluates_like_its_index_says(name, tmp_path):
    """evaluate.py checkpoint=pretrained/NAME on the index's first episodes gives its recorded outcomes."""
    entry = json.loads(INDEX.read_text())[name]
    policy = load_policy(name)
    assert policy.identity["controller"] == entry["controller"] and policy.identity["snake"] == entry["snake"]
    n = len(entry["first_episodes"])
    r = subprocess.run([sys.executable, str(ROOT / "evaluate.py"), f"checkpoint=pretrained/{name}", f"episodes={n}",
                        f"batch={n}", "threads=1", f"eval_seed={entry['eval_seed']}", f"hydra.run.dir={tmp_path}"],
                       capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    run = json.loads((tmp_path / "metrics.json").read_text())["runs"][0]
    m = run["metrics"]
    got = [int(x) for x in (tmp_path / f"episodes_{entry['label']}.csv").read_text().splitlines()[1:]
           for x in [x.split(",")[3]]]
    # the outcome of each of these episodes, as committed. A different CPU's round-off may flip a close call; a
    # vanilla torque policy's trajectories follow the CPU's vector ISA much further (tests/test_results.py: 6-14 of
    # 64 outcomes differ between AVX2 and AVX-512), so it is allowed two flips of 8
    slack = 2 if entry["controller"] == "torque" else 1
    # 8 episodes under another arithmetic would be new draws, which no bound on 8 can tell from a broken policy
    assert same_arithmetic(entry, run["physics"]), (
        f"pretrained/{name} was checked under {entry.get('physics', UNRECORDED)}, the kernel is now "
        f"{run['physics']}: run `python -m spikingsoft.pretrained --recheck {name}` and commit the index")
    assert sum(a == b for a, b in zip(got, entry["first_episodes"])) >= n - slack, (got, entry["first_episodes"])
    assert m["episodes"] == n


def test_recheck_replays_the_check_and_records_its_arithmetic(tmp_path, monkeypatch):
    """After a change of the kernel's arithmetic, `recheck` plays a shipped policy's 8 episodes again and stores
    their outcomes with the arithmetic that played them; the 1000-target figures stay."""
    import shutil

    import spikingsoft.pretrained as pt
    from spikingsoft.fused.build import ARITHMETIC

    entry = {**json.loads(INDEX.read_text())["dts_3x3"], "first_episodes": [0] * 8}
    entry.pop("physics", None)
    shutil.copytree(PRETRAINED / "dts_3x3", tmp_path / "dts_3x3")
    for name, value in (("PRETRAINED", tmp_path), ("INDEX_JSON", tmp_path / "index.json"),
                        ("INDEX_MD", tmp_path / "INDEX.md")):
        monkeypatch.setattr(pt, name, value)
    pt.write_index({"dts_3x3": entry})
    got = pt.recheck("dts_3x3")
    saved = json.loads((tmp_path / "index.json").read_text())["dts_3x3"]
    assert saved == got and saved["physics"] == f"fused-{ARITHMETIC}" and saved["success"] == entry["success"]
    assert saved["first_episodes"] == json.loads(INDEX.read_text())["dts_3x3"]["first_episodes"]  # as shipped
    assert "| `dts_3x3` |" in (tmp_path / "INDEX.md").read_text()


def test_shipping_with_a_many_run_evaluation_is_one_sentence(tmp_path):
    ev = tmp_path / "metrics.json"
    ev.write_text(json.dumps({"runs": [{"metrics": {}}, {"metrics": {}}]}))
    r = subprocess.run([sys.executable, "-m", "spikingsoft.pretrained", "x", "pretrained/dts_3x3", str(ev),
                        "--command", "c"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert r.stderr.strip() == f"error: {ev} holds 2 runs; give the metrics.json of this run's evaluation."
    assert not (ROOT / "pretrained" / "x").exists()


def test_shipping_refuses_the_evaluation_of_another_checkpoint(tmp_path):
    """A results run's metrics.json (one entry, with frames) is accepted only for the checkpoint it evaluated."""
    ev = tmp_path / "metrics.json"
    ev.write_text(json.dumps({"label": "x", "metrics": {"success_rate": 0.5}, "frames": 123}))
    r = subprocess.run([sys.executable, "-m", "spikingsoft.pretrained", "x", "pretrained/dts_3x3", str(ev),
                        "--command", "c"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    frames = torch.load(PRETRAINED / "dts_3x3" / "checkpoint.pt", weights_only=False)["frames"]
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert r.stderr.strip() == (f"error: {ev} is the evaluation of a checkpoint at 123 frames, not of "
                                f"pretrained/dts_3x3/checkpoint.pt ({frames} frames).")
    assert not (ROOT / "pretrained" / "x").exists()


def test_recheck_of_a_name_not_shipped_is_one_sentence():
    shipped = ", ".join(sorted(json.loads(INDEX.read_text())))
    r = subprocess.run([sys.executable, "-m", "spikingsoft.pretrained", "--recheck", "dts_9x9"], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 1 and r.stderr.strip() == f"error: 'dts_9x9' is not a shipped policy; shipped: {shipped}"


def test_remove_deletes_the_policy_and_its_index_entry(tmp_path, monkeypatch):
    """`remove` stops shipping a policy: its folder, index entry and INDEX.md row go, the others stay."""
    import shutil

    import spikingsoft.pretrained as pt

    index = json.loads(INDEX.read_text())
    for name in ("dts_3x3", "torque_3x3"):
        shutil.copytree(PRETRAINED / name, tmp_path / name)
    for name, value in (("PRETRAINED", tmp_path), ("INDEX_JSON", tmp_path / "index.json"),
                        ("INDEX_MD", tmp_path / "INDEX.md")):
        monkeypatch.setattr(pt, name, value)
    pt.write_index({k: index[k] for k in ("dts_3x3", "torque_3x3")})
    pt.remove("torque_3x3")
    assert not (tmp_path / "torque_3x3").exists() and (tmp_path / "dts_3x3" / "checkpoint.pt").exists()
    assert json.loads((tmp_path / "index.json").read_text()) == {"dts_3x3": index["dts_3x3"]}
    md = (tmp_path / "INDEX.md").read_text()
    assert "| `dts_3x3` |" in md and "torque_3x3" not in md
    with pytest.raises(ConfigError, match=r"^'torque_3x3' is not a shipped policy; shipped: dts_3x3$"):
        pt.remove("torque_3x3")
