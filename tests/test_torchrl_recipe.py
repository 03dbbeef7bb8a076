"""The default TorchRL recipe's pieces against their references: Stable-Baselines3's reward normalisation and
Gaussian policy, the orthogonal initialisation's gains, the flat-parameter Adam against per-layer Adam, the
composed default config, and checkpoints of the earlier recipe still resuming."""

from __future__ import annotations

import copy
import dataclasses
import json
import math

import numpy as np
import pytest
import torch

from spikingsoft.errors import ConfigError
from spikingsoft.training import checkpoint as ckpt_io
from spikingsoft.training.flat_params import flatten_parameters
from spikingsoft.training.networks import Mirrored, make_actor_critic
from spikingsoft.training.ppo import PPOConfig, Trainer, flat_adam_state
from spikingsoft.training.reward_norm import ReturnNorm

from test_training import tiny_cfg


def test_return_norm_matches_sb3_vecnormalize_statistics():
    """The return statistics after a rollout are SB3's RunningMeanStd's after the same steps, one at a time."""
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    g = torch.Generator().manual_seed(0)
    B, T, gamma = 5, 40, 0.99
    reward = -torch.rand(B, T, generator=g, dtype=torch.float64) * 3
    reward[1, 7] = -5000.0  # a destruction
    done = torch.rand(B, T, generator=g) < 0.08
    norm = ReturnNorm(B, gamma)
    ours = norm(reward, done)
    # SB3's VecNormalize._update_reward + normalize_reward, step by step
    rms, ret = RunningMeanStd(shape=()), np.zeros(B)
    for t in range(T):
        ret = ret * gamma + reward[:, t].numpy()
        rms.update(ret)
        ret[done[:, t].numpy()] = 0.0
    assert float(norm.mean) == pytest.approx(rms.mean, rel=1e-12)
    assert float(norm.var) == pytest.approx(rms.var, rel=1e-12)
    assert float(norm.count) == pytest.approx(rms.count, rel=1e-12)
    np.testing.assert_allclose(norm.returns.numpy(), ret, rtol=1e-12)
    expected = np.clip(reward.numpy() / np.sqrt(rms.var + 1e-8), -10, 10)
    np.testing.assert_allclose(ours.numpy(), expected, rtol=1e-6)
    assert ours[1, 7] == ours.min() and bool((ours.abs() <= 10).all())  # the destruction weighs most, within ±clip


def test_per_step_return_norm_scales_each_step_as_sb3_vecnormalize():
    """`ppo.reward_norm_update=step`: step t's rewards are divided by the std of every return up to step t, as
    VecNormalize's step_wait does; the statistics after the rollout are those of the whole-rollout update."""
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    g = torch.Generator().manual_seed(4)
    B, T, gamma = 6, 30, 0.99
    reward = -torch.rand(B, T, generator=g, dtype=torch.float64) * 3
    reward[2, 11] = -5000.0
    done = torch.rand(B, T, generator=g) < 0.1
    per_step, whole = ReturnNorm(B, gamma), ReturnNorm(B, gamma)
    ours = per_step(reward, done, per_step=True)
    rms, ret, expected = RunningMeanStd(shape=()), np.zeros(B), np.empty((B, T))
    for t in range(T):  # VecNormalize.step_wait: returns, ret_rms.update, normalize_reward, returns[dones] = 0
        ret = ret * gamma + reward[:, t].numpy()
        rms.update(ret)
        expected[:, t] = np.clip(reward[:, t].numpy() / np.sqrt(rms.var + 1e-8), -10, 10)
        ret[done[:, t].numpy()] = 0.0
    np.testing.assert_allclose(ours.numpy(), expected, rtol=1e-10)
    once = whole(reward, done)
    assert not torch.allclose(ours[:, :5], once[:, :5], rtol=1e-3)  # early steps: another scale
    for k in ("mean", "var", "count", "returns"):
        torch.testing.assert_close(getattr(per_step, k), getattr(whole, k), rtol=1e-10, atol=1e-12)


def test_gaussian_actor_is_sb3s_diagonal_gaussian_with_orthogonal_init():
    torch.manual_seed(0)
    actor, critic, _ = make_actor_critic(23, 6, -3.25, 3.25, [64, 64], distribution="gaussian", init="orthogonal",
                                         log_std_init=-0.5)
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    obs = torch.randn(7, 23)
    td = actor(TensorDict({"observation": obs}, [7]))
    loc, scale, a = td["loc"], td["scale"], td["action"]
    assert torch.allclose(scale, torch.full_like(scale, math.exp(-0.5)))
    # log-probability of the unsquashed sample: SB3's DiagGaussianDistribution (sum over action dimensions)
    lp = (-((a - loc) ** 2) / (2 * scale**2) - scale.log() - math.log(math.sqrt(2 * math.pi))).sum(-1)
    assert torch.allclose(td["action_log_prob"], lp, atol=1e-5)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        assert torch.equal(actor(TensorDict({"observation": obs}, [7]))["action"], loc)
    # orthogonal gains: W Wᵀ = gain² I on the square hidden layer, 0.01 on the policy head, 1 on the value head
    pol = [m for m in actor.modules() if isinstance(m, torch.nn.Linear)]
    val = [m for m in critic.modules() if isinstance(m, torch.nn.Linear)]
    eye = torch.eye(64)
    assert torch.allclose(pol[1].weight @ pol[1].weight.T, 2 * eye, atol=1e-5)
    assert torch.allclose(pol[2].weight @ pol[2].weight.T, 1e-4 * torch.eye(6), atol=1e-9)
    assert torch.allclose(val[2].weight @ val[2].weight.T, torch.ones(1, 1), atol=1e-6)
    assert all(float(m.bias.detach().abs().max()) == 0 for m in pol + val)


def test_flat_parameter_adam_equals_per_layer_adam():
    """Adam over one flat parameter (the trainer's) takes the same steps as Adam over each layer's tensors."""
    def model():
        torch.manual_seed(3)
        return torch.nn.Sequential(torch.nn.Linear(5, 8), torch.nn.Tanh(), torch.nn.Linear(8, 2))

    x, y = torch.randn(16, 5), torch.randn(16, 2)
    ref, flat_model = model(), model()
    opt_ref = torch.optim.Adam(ref.parameters(), lr=1e-2, eps=1e-5)
    flat = flatten_parameters(list(flat_model.parameters()))
    opt = torch.optim.Adam([flat], lr=1e-2, eps=1e-5, fused=True)
    for _ in range(5):
        opt_ref.zero_grad()
        ((ref(x) - y) ** 2).mean().backward()
        torch.nn.utils.clip_grad_norm_(list(ref.parameters()), 0.1)
        opt_ref.step()
        flat.grad.zero_()
        ((flat_model(x) - y) ** 2).mean().backward()
        assert flat.grad.abs().sum() > 0  # backward wrote into the flat gradient through the layers' views
        torch.nn.utils.clip_grad_norm_(flat, 0.1)
        opt.step()
    for a, b in zip(ref.parameters(), flat_model.parameters()):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    # an Adam state saved per layer (the trainer before flat parameters) loads as the flat one
    merged = flat_adam_state(opt_ref.state_dict())
    torch.testing.assert_close(merged["state"][0]["exp_avg"], opt.state_dict()["state"][0]["exp_avg"],
                               rtol=1e-4, atol=1e-7)


def test_default_recipe_is_torchrl_and_the_dataclass_is_the_config():
    from spikingsoft.gym_env import compose_config

    cfg = compose_config("dts", "3x3")
    assert cfg["ppo"]["trainer"] == "torchrl" and cfg["num_envs"] == 64 and cfg["threads"] == "auto"
    c = PPOConfig.from_dict(cfg["ppo"])
    assert (c.steps_per_env * cfg["num_envs"], c.minibatch_size, c.epochs, c.lr, c.lr_schedule, c.entropy_coeff,
            c.time_limit, c.loss_critic_type, c.distribution, c.init, c.reward_norm, c.adam_eps, c.obs_norm) == \
        (8192, 64, 10, 3e-4, "linear", 0.0, 50.0, "l2", "gaussian", "orthogonal", "return", 1e-5, "diag")
    assert c.snapshots == (1_000_000, 3_000_000, 5_000_000, 7_000_000) and c.compile
    assert dataclasses.replace(c, snapshots=(), compile=False) == PPOConfig()  # defaults are the config's
    smoke = compose_config("dts", "3x3", ["ppo=smoke"])
    assert smoke["ppo"]["total_frames"] == 192 and not smoke["ppo"]["compile"]
    assert smoke["ppo"]["distribution"] == "gaussian"
    old = PPOConfig.from_dict(compose_config("dts", "3x3", ["ppo=tanh_normal"])["ppo"])
    assert (old.distribution, old.reward_norm, old.lr, old.minibatch_size) == ("tanh_normal", "scale", 1e-3, 512)
    assert c.mirror and not old.mirror  # mirror-symmetric since 2026-12-21; the recipe before 2026-12-17 was not
    # ppo=unmirrored: the default as it was from 2026-12-17 to 2026-12-21, every other key the same
    plain = compose_config("dts", "3x3", ["ppo=unmirrored"])
    assert plain["ppo"]["mirror"] is False and plain["num_envs"] == cfg["num_envs"]
    assert {k: v for k, v in plain["ppo"].items() if k != "mirror"} == \
        {k: v for k, v in cfg["ppo"].items() if k != "mirror"}


def test_a_run_saved_before_the_mirror_key_resumes_and_plays_unmirrored(tmp_path):
    cfg = tiny_cfg(total=16)
    t = Trainer(cfg, tmp_path)
    t.train(progress=False)
    assert any(isinstance(m, Mirrored) for m in t.actor.modules())  # the default recipe's actor is mirrored
    ck = ckpt_io.load(tmp_path)
    ck["config"]["ppo"] = {k: v for k, v in ck["config"]["ppo"].items() if k != "mirror"}  # as written before it
    plain = Trainer({**cfg, "ppo": {**cfg["ppo"], "mirror": False}}, tmp_path / "plain")
    ck["actor"], ck["critic"] = plain.actor.state_dict(), plain.critic.state_dict()
    ck["optimizer"] = plain.optim.state_dict()
    ck["config"]["ppo"]["total_frames"] = 32
    r = Trainer(ck["config"], tmp_path, resume=ck)
    assert not r.ppo.mirror and not any(isinstance(m, Mirrored) for m in r.actor.modules())
    r.train(progress=False)
    assert ckpt_io.load(tmp_path)["frames"] == 32


def test_ppo_sb3_without_stable_baselines3_says_how_to_install(tmp_path, monkeypatch):
    import importlib.util

    from spikingsoft.training.run import make_trainer

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda n, *a: None if n == "stable_baselines3" else real(n, *a))
    with pytest.raises(ConfigError) as e:
        make_trainer({**tiny_cfg(), "ppo": {"trainer": "sb3"}}, tmp_path)
    assert str(e.value) == ("ppo=sb3 needs Stable-Baselines3, which is not installed; install it with "
                            "pip install -e '.[sb3]' (or train with the default ppo=torchrl).")


def test_a_run_of_the_earlier_recipe_resumes(tmp_path):
    """A tanh_normal run whose checkpoint predates the recipe's keys and kept Adam per layer continues."""
    cfg = tiny_cfg(total=16)
    cfg["ppo"].update(distribution="tanh_normal", init="default", reward_norm="scale", adam_eps=1e-8)
    t = Trainer(cfg, tmp_path)
    t.train(progress=False)
    ck = ckpt_io.load(tmp_path)
    for k in ("distribution", "init", "reward_norm", "adam_eps", "log_std_init", "compile"):
        del ck["config"]["ppo"][k]  # as written before these settings existed
    sizes = [p.numel() for p in t.loss.parameters()]
    flat = ck["optimizer"]["state"][0]
    per, off = {}, 0
    for i, n in enumerate(sizes):  # as Adam saved it when it held one tensor per layer
        per[i] = {"step": flat["step"].clone(), "exp_avg": flat["exp_avg"][off:off + n],
                  "exp_avg_sq": flat["exp_avg_sq"][off:off + n]}
        off += n
    ck["optimizer"] = {"state": per, "param_groups": [{**ck["optimizer"]["param_groups"][0],
                                                        "params": list(range(len(sizes)))}]}
    ck["config"]["ppo"]["total_frames"] = 32
    r = Trainer(ck["config"], tmp_path, resume=ck)
    assert r.ppo.distribution == "tanh_normal" and r.reward_norm is None
    torch.testing.assert_close(r.optim.state_dict()["state"][0]["exp_avg"], flat["exp_avg"])
    r.train(progress=False)
    assert ckpt_io.load(tmp_path)["frames"] == 32


def test_ppo_gpu_is_the_default_recipe_at_4096_snakes_with_a_kl_adaptive_lr_and_runs_on_cpu(tmp_path):
    from spikingsoft.gym_env import compose_config

    cfg = compose_config("dts", "3x3", ["ppo=gpu"])
    default = compose_config("dts", "3x3")
    assert (cfg["device"], cfg["num_envs"], cfg["ppo"]["steps_per_env"], cfg["ppo"]["minibatch_size"]) == \
        ("cuda", 4096, 32, 4096)
    # the KL-adaptive learning rate measured in results/turn_3x6/gpu_on_cpu/, in place of the linear schedule
    assert (cfg["ppo"]["lr_schedule"], cfg["ppo"]["lr"], cfg["ppo"]["lr_min"], cfg["ppo"]["desired_kl"]) == \
        ("kl", 1e-3, 1e-5, 0.01)
    own = ("steps_per_env", "minibatch_size", "lr_schedule", "lr", "lr_min")
    same = {k: v for k, v in cfg["ppo"].items() if k not in own}
    assert same == {k: v for k, v in default["ppo"].items() if k not in own}
    # the same config on the CPU, scaled down: one update of 4 snakes x 32 steps in 2 minibatches
    small = {**cfg, "device": "cpu", "num_envs": 4, "env": {**cfg["env"], "compile": False, "control_hz": 20.0},
             "ppo": {**cfg["ppo"], "total_frames": 128, "minibatch_size": 64, "compile": False, "time_limit": 0.4}}
    Trainer(small, tmp_path).train(progress=False)
    assert ckpt_io.load(tmp_path)["frames"] == 128


def test_the_trainers_loss_gives_clipppolosss_functional_gradients_bitwise(tmp_path):
    """The trainer builds ClipPPOLoss on the modules' own parameters (functional=False, for speed): its losses
    and gradients are those of TorchRL's default functional loss, bit for bit."""
    from tensordict import TensorDict
    from torchrl.objectives import ClipPPOLoss

    t = Trainer(tiny_cfg(), tmp_path)
    g = torch.Generator().manual_seed(1)
    mb = TensorDict({"observation": torch.randn(32, 23, generator=g), "action": torch.randn(32, 6, generator=g),
                     "action_log_prob": torch.randn(32, generator=g) - 8, "advantage": torch.randn(32, 1, generator=g),
                     "value_target": torch.randn(32, 1, generator=g)}, [32])
    t.flat.grad.zero_()
    total, _ = t.minibatch_loss(mb)
    total.backward()
    ours = t.flat.grad.clone()
    reference = ClipPPOLoss(t.actor, t.critic, clip_epsilon=0.2, entropy_bonus=False, critic_coeff=0.5,
                            loss_critic_type="l2", normalize_advantage=True)
    t.flat.grad.zero_()
    out = reference(mb)
    (out["loss_objective"] + out["loss_critic"]).backward()
    assert torch.equal(total.detach(), (out["loss_objective"] + out["loss_critic"]).detach())
    assert ours.abs().sum() > 0 and torch.equal(ours, t.flat.grad)


def test_default_path_and_shipped_policies_need_no_stable_baselines3(tmp_path):
    """With Stable-Baselines3 unimportable, train.py trains the default recipe and evaluate.py plays a shipped
    policy and a committed run that SB3 trained (exported to our format): SB3 is an optional extra, not a core
    dependency."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    block = "import sys, runpy; sys.modules['stable_baselines3'] = None; sys.argv = sys.argv[1:]; " \
            "runpy.run_path(sys.argv[0], run_name='__main__')"
    run = tmp_path / "run"
    train = subprocess.run([sys.executable, "-c", block, "train.py", "ppo=smoke", "num_envs=4", "ppo.steps_per_env=4",
                            "ppo.total_frames=16", "env.control_hz=20", "ppo.time_limit=0.4", "threads=1",
                            f"hydra.run.dir={run}"], cwd=root, capture_output=True, text=True, timeout=300)
    assert train.returncode == 0, train.stderr[-2000:]
    assert ckpt_io.load(run)["frames"] == 16
    shipped_seed = json.loads((root / "pretrained" / "index.json").read_text())["dts_3x3"]["seed"]
    sb3_seed = next(s for s in (0, 1, 2) if s != shipped_seed)  # another seed: the two labels stay apart
    sb3_run = f"results/table1/ppo_sb3/runs/dts_3x3_seed{sb3_seed}"
    assert ckpt_io.load(root / sb3_run)["policy_format"] == "sb3"  # trained by SB3
    ev = subprocess.run([sys.executable, "-c", block, "evaluate.py", f"checkpoint=[pretrained/dts_3x3,{sb3_run}]",
                         "episodes=2", "batch=2", "threads=1", f"hydra.run.dir={tmp_path / 'eval'}"], cwd=root,
                        capture_output=True, text=True, timeout=300)
    assert ev.returncode == 0, ev.stderr[-2000:]
    played = json.loads((tmp_path / "eval" / "metrics.json").read_text())["runs"]
    assert [r["label"] for r in played] == [f"dts_3x3_seed{shipped_seed}", f"dts_3x3_seed{sb3_seed}"]
    sb3 = subprocess.run([sys.executable, "-c", block, "train.py", "ppo=sb3", f"hydra.run.dir={tmp_path / 'sb3'}"],
                         cwd=root, capture_output=True, text=True, timeout=300)
    assert sb3.returncode != 0 and "Traceback" not in sb3.stderr
    assert sb3.stderr.strip().splitlines()[-1] == (
        "error: ppo=sb3 needs Stable-Baselines3, which is not installed; install it with pip install -e '.[sb3]' "
        "(or train with the default ppo=torchrl).")


def test_training_runs_physics_on_the_runs_threads_and_torch_ops_on_update_threads(tmp_path):
    seen = []
    t = Trainer(tiny_cfg(total=16), tmp_path)
    assert t.task.kernel == "fused"
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        t.train(progress=False, on_iteration=lambda tr, m: seen.append((torch.get_num_threads(), tr.task.loop_threads)))
        assert seen == [(1, 2)] and torch.get_num_threads() == 2 and t.task.loop_threads is None
    finally:
        torch.set_num_threads(before)


@pytest.mark.parametrize("mirror", [False, True])
def test_a_batchs_stacked_step_is_each_runs_own_eager_step_and_its_state_is_adams(tmp_path, mirror):
    """`sgd_step.StackedStep` steps every run of a batch at once: vmap over the runs of loss, gradient, clip and Adam,
    compiled with ppo.compile (two minibatches per call). Run k of a batch of two, on its own minibatches, with its own
    observation statistics and learning rate, gets the parameters, Adam state and logged losses that backward +
    clip_grad_norm_ + torch.optim.Adam give a single run of its seed one minibatch at a time (sgd_step.EagerStep);
    a checkpoint of a batch's run resumes as a single run and steps on alike. The mirrored networks' two images are
    summed in another order when compiled: float32 round-off, 2e-5 after six steps."""
    from spikingsoft.training.sgd_step import EagerStep

    g = torch.Generator().manual_seed(3)
    stats = [torch.randn(200, 23, generator=g) * 3 + 1, torch.randn(200, 23, generator=g) * 2 - 1]
    batches = [[(torch.randn(16, 23, generator=g) * 3 + 1, torch.randn(16, 6, generator=g),
                 torch.randn(16, generator=g) - 8, torch.randn(16, 1, generator=g) * 5,
                 torch.randn(16, 1, generator=g)) for _ in range(6)] for _ in range(2)]
    lrs = [1e-2, 4e-3]

    def cfg(seed, compiled, dtype):
        c = {**tiny_cfg(seed=seed), "dtype": dtype}
        c["ppo"] = {**c["ppo"], "compile": compiled, "max_grad_norm": 0.5, "lr": lrs[seed], "mirror": mirror}
        return c

    # eager in float64: the same arithmetic to 1e-15; compiled in float32: vmapped (batched) matrix products round
    # otherwise than one run's, and Adam's division by sqrt(v) magnifies that where v is small
    for compiled, dtype, atol in ((False, "float64", 1e-12), (True, "float32", 5e-5)):
        dt = getattr(torch, dtype)
        refs = []  # each run alone, PyTorch's own arithmetic
        for seed in (0, 1):
            ref = Trainer(cfg(seed, False, dtype), tmp_path / f"ref{seed}{dtype}")
            ref.norm.update(stats[seed])
            eager = EagerStep(ref.minibatch_loss, ref.flat, ref.optim, 0.5, ref.loss_keys)
            refs.append((ref, torch.stack([eager(*(x.to(dt) for x in mb)) for mb in batches[seed]]), eager))
        t = Trainer([cfg(0, compiled, dtype), cfg(1, compiled, dtype)],
                    [tmp_path / f"{compiled}0", tmp_path / f"{compiled}1"])
        for r, st in zip(t.runs, stats):
            r.norm.update(st)
        calls = [tuple(torch.stack([torch.stack([batches[k][j][q] for j in (i, i + 1)]) for k in (0, 1)]).to(dt)
                       for q in range(5)) for i in range(0, 6, 2)]
        parts = torch.cat([t.sgd_step.steps(*c) for c in calls], 1)  # (runs, steps, logged)
        for k, (r, (ref, ref_parts, _)) in enumerate(zip(t.runs, refs)):
            assert not torch.equal(r.flat, Trainer(cfg(k, False, dtype), tmp_path / "fresh").flat)  # it stepped
            torch.testing.assert_close(r.flat.detach(), ref.flat.detach(), rtol=1e-5, atol=atol)
            torch.testing.assert_close(parts[k], ref_parts, rtol=1e-4, atol=atol)
            se, sb = ref.optim.state_dict()["state"][0], r.optim.state_dict()["state"][0]
            assert float(sb["step"]) == float(se["step"]) == 6
            for key in ("exp_avg", "exp_avg_sq"):
                torch.testing.assert_close(sb[key], se[key], rtol=1e-4, atol=1e-5 * float(se[key].abs().max()))
            obs = stats[k][:5].to(dt)  # the run's own modules see the new values
            torch.testing.assert_close(r.actor(observation=obs)[1], ref.actor(observation=obs)[1], rtol=1e-5,
                                       atol=atol)
    # resume: run 1's checkpoint continues as a single run; its restored Adam state is the one the next step updates
    ckpt_io.save_atomic(t.state(1), tmp_path / "True1" / "checkpoint.pt")
    ck = ckpt_io.load(tmp_path / "True1")
    assert ck["config"]["ppo"]["compile"] is True and ck["config"]["seed"] == 1
    again = Trainer(ck["config"], tmp_path / "resumed", resume=ck)
    torch.testing.assert_close(again.flat.detach(), t.runs[1].flat.detach(), rtol=0, atol=0)
    again.sgd_step(*(x.unsqueeze(0) for x in batches[1][0]))
    ref, _, eager = refs[1]
    eager(*batches[1][0])  # the float32 reference, six steps in
    assert float(again.optim.state_dict()["state"][0]["step"]) == 7
    torch.testing.assert_close(again.flat.detach(), ref.flat.detach(), rtol=1e-5, atol=atol)


def test_one_update_is_stable_baselines3s_ppo_update_on_the_same_rollout(tmp_path):
    """The default trainer's update (its reward scale, GAE over time-outs and touches, ClipPPOLoss, clip, Adam) gives
    the weights Stable-Baselines3's own `PPO.train` gives from the same rollout, the same initial weights and the
    same minibatch order, to float32 round-off (1e-6 against moves of ~1e-2): the two recipes differ only in how
    they collect (rollout shape, when the normalisers' statistics update), not in what PPO computes."""
    gym = pytest.importorskip("gymnasium")
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import DummyVecEnv

    from torchrl.collectors import Collector

    E, T = 4, 12
    cfg = tiny_cfg(seed=5, total=10 * E * T)
    # episodes of 8 steps: time-outs; SB3's MlpPolicy is a plain MLP, so the mirror is off
    cfg["ppo"].update(steps_per_env=T, epochs=3, minibatch_size=8, compile=False, mirror=False)
    t = Trainer(cfg, tmp_path)
    collector = Collector(t.env, t.policy, frames_per_batch=E * T, total_frames=E * T,
                          auto_register_policy_transforms=False)
    data = next(iter(collector))
    nxt = data["next"]
    term = nxt["terminated"].clone()
    term[1, 3] = term[2, 9] = True  # two touches: ends without bootstrap, beside the time-outs' bootstrapped ends
    nxt["terminated"], nxt["done"] = term, nxt["done"] | term
    data["next"] = nxt
    assert int(nxt["truncated"].sum()) >= 4 and bool((nxt["truncated"] & nxt["terminated"]).sum() == 0)
    t.norm.update(data["observation"] * 1.5 + 0.3)  # statistics unlike the rollout's: ratios start away from 1
    norm = copy.deepcopy(t.norm)
    init = {k: copy.deepcopy(m.state_dict()) for k, m in (("actor", t.actor), ("critic", t.critic))}
    orders, scaled = [], {}
    estimator = t.runs[0].advantage  # GAE on the critics' values of the rollout (Trainer.values)
    randperm, gae = torch.randperm, estimator.forward

    def recorded_randperm(*a, **k):
        orders.append(randperm(*a, **k))
        return orders[-1]

    def recorded_gae(td, *a, **k):
        scaled["reward"] = td["next", "reward"].squeeze(-1).clone()
        return gae(td, *a, **k)

    torch.randperm, estimator.forward = recorded_randperm, recorded_gae
    try:
        t._update(data)
    finally:
        torch.randperm = randperm
    lr = t.optim.param_groups[0]["lr"]

    lo, hi = t.task.controller.action_bounds
    D, A = t.task.obs_dim, t.task.action_dim

    class Spaces(gym.Env):
        observation_space = gym.spaces.Box(-np.inf, np.inf, (D,), np.float32)
        action_space = gym.spaces.Box(lo, hi, (A,), np.float32)

    p = t.ppo
    sb3 = PPO("MlpPolicy", DummyVecEnv([Spaces] * E), learning_rate=lr, n_steps=T, batch_size=p.minibatch_size,
              n_epochs=p.epochs, gamma=p.gamma, gae_lambda=p.lmbda, clip_range=p.clip_epsilon, ent_coef=0.0,
              vf_coef=p.critic_coeff, max_grad_norm=p.max_grad_norm, device="cpu", seed=0,
              policy_kwargs={"net_arch": {"pi": [64, 64], "vf": [64, 64]}, "activation_fn": torch.nn.Tanh})
    sb3.set_logger(configure(None, []))
    pol = sb3.policy
    linears = lambda m: [x for x in m.modules() if isinstance(x, torch.nn.Linear)]
    theirs = linears(pol.mlp_extractor.policy_net) + [pol.action_net] + linears(pol.mlp_extractor.value_net) \
        + [pol.value_net]
    start_actor, start_critic = copy.deepcopy(t.actor), copy.deepcopy(t.critic)
    start_actor.load_state_dict(init["actor"])
    start_critic.load_state_dict(init["critic"])
    with torch.no_grad():
        for a, b in zip(linears(start_actor) + linears(start_critic), theirs):
            b.weight.copy_(a.weight)
            b.bias.copy_(a.bias)
        pol.log_std.copy_(next(v for k, v in init["actor"].items() if k.endswith("state_independent_scale")))

    # SB3's rollout buffer from the same steps: VecNormalize's observations, a time-out's reward + γ V(last obs)
    obs, last = norm(data["observation"]).detach(), norm(nxt["observation"]).detach()
    with torch.no_grad():
        value = lambda o: pol.predict_values(o.reshape(-1, D)).reshape(o.shape[:-1])
        v, v_last = value(obs), value(last)
    done = nxt["done"].squeeze(-1)
    timeout = nxt["truncated"].squeeze(-1)
    rb, start = sb3.rollout_buffer, np.zeros(E, np.float32)
    rb.reset()
    for s in range(T):
        r = scaled["reward"][:, s] + p.gamma * v_last[:, s] * timeout[:, s]
        rb.add(obs[:, s].numpy(), data["action"][:, s].numpy(), r.numpy(), start, v[:, s],
               data["action_log_prob"][:, s])
        start = done[:, s].numpy().astype(np.float32)
    rb.compute_returns_and_advantage(v_last[:, -1], done[:, -1].numpy())
    queue = [o.numpy() for o in orders]
    draw = np.random.permutation
    np.random.permutation = lambda n: queue.pop(0)  # RolloutBuffer.get's one draw per epoch
    try:
        sb3.train()
    finally:
        np.random.permutation = draw
    assert len(orders) == p.epochs and not queue
    moved = max(float((a.weight - b.weight).detach().abs().max())
                for a, b in zip(linears(t.actor) + linears(t.critic), linears(start_actor) + linears(start_critic)))
    gap = max(float((a.weight - b.weight).detach().abs().max())
              for a, b in zip(linears(t.actor) + linears(t.critic), theirs))
    assert moved > 1e-3 and gap < 1e-6, (moved, gap)
    ours_std = next(v for k, v in t.actor.state_dict().items() if k.endswith("state_independent_scale"))
    torch.testing.assert_close(ours_std, pol.log_std.detach(), rtol=0, atol=1e-6)


def test_networks_do_not_import_the_trainer():
    """networks.py sits below ppo.py: playing a saved actor needs no trainer (the old networks -> ppo -> networks
    import circle); both read a saved run's missing keys from saved_runs."""
    code = ("import sys, spikingsoft.training.networks as n; from spikingsoft.training.saved_runs import saved_recipe; "
            "assert 'spikingsoft.training.ppo' not in sys.modules; "
            "r = saved_recipe({'hidden': [32]}); assert r['distribution'] == 'tanh_normal' and r['hidden'] == [32]")
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
