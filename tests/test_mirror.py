"""The task's mirror symmetry (y -> -y) and the mirror-symmetric actor and critic of ppo.mirror."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from spikingsoft.config import build_task
from spikingsoft.errors import ConfigError
from spikingsoft.evaluation import checkpoint_policy
from spikingsoft.training import checkpoint as ckpt_io
from spikingsoft.training.networks import Mirrored, make_actor_critic
from spikingsoft.training.ppo import PPOConfig, Trainer

from test_training import tiny_cfg


def task(controller, B=4, snake=(3, 3), friction=True):
    return build_task({"controller": {"name": controller},
                       "snake": {"segments": snake[0], "nodes": snake[1], "friction": friction},
                       "num_envs": B, "dtype": "float64", "env": {"compile": False}})


@pytest.mark.parametrize("controller", ["dts", "torque"])
def test_the_mirror_image_of_an_episode_is_an_episode(controller):
    """From the straight start, the mirrored actions on mirrored targets give the mirrored observations and the
    same rewards, bit for bit, step after step: the physics, the controller and the observation layout agree on
    the signs. Without the friction plane: PyElastica's friction normalises the slip direction by |u + 1e-14|,
    which differs in the last bit between a vector and its mirror image, and its forward/backward switch at zero
    axial speed grows that into a different trajectory within a step, as any round-off does (a symmetry of the
    task, not of its floating point)."""
    a, b = task(controller, friction=False), task(controller, friction=False)
    obs_sign, act_sign = (torch.tensor(s, dtype=torch.float64) for s in a.mirror())
    g = torch.Generator().manual_seed(1)
    targets = torch.stack((torch.rand(4, generator=g, dtype=torch.float64) * 8 - 2,
                           torch.rand(4, generator=g, dtype=torch.float64) * 8 - 4))
    oa = a.reset(targets=targets)
    ob = b.reset(targets=targets * torch.tensor([[1.0], [-1.0]], dtype=torch.float64))
    assert torch.equal(ob, oa * obs_sign)
    lo, hi = a.controller.action_bounds
    moved = 0.0
    for _ in range(4):
        act = lo + (hi - lo) * torch.rand(4, a.action_dim, generator=g, dtype=torch.float64)
        ra, rb = a.step(act), b.step(act * act_sign)
        assert torch.equal(rb.obs, ra.obs * obs_sign) and torch.equal(rb.reward, ra.reward)
        moved = max(moved, float(a.rod.x[1].abs().max()))
    assert moved > 1e-3  # the snakes bent out of the x axis: the mirror had something to mirror


def test_mirrored_actor_and_critic_are_equivariant():
    t = task("dts", snake=(3, 6))
    obs_sign, act_sign = t.mirror()
    actor, critic, _ = make_actor_critic(t.obs_dim, t.action_dim, -3.25, 3.25, [64, 64], torch.float64,
                                         mirror=(obs_sign, act_sign))
    x = torch.randn(7, t.obs_dim, dtype=torch.float64) * 3
    xm = x * torch.tensor(obs_sign, dtype=torch.float64)
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        y, ym = (actor(TensorDict({"observation": o}, [7]))["action"] for o in (x, xm))
        v, vm = (critic(TensorDict({"observation": o}, [7]))["state_value"] for o in (x, xm))
    # equal to round-off: the pair goes through each layer as one matrix product, and a GEMM kernel may round a
    # row differently by its place in the batch (an AVX2 CPU does for batches of 7: 1 ulp; not for 8, 16, 64)
    torch.testing.assert_close(ym, y * torch.tensor(act_sign, dtype=torch.float64), rtol=1e-13, atol=1e-15)
    torch.testing.assert_close(v, vm, rtol=1e-13, atol=1e-15)
    assert float(y.abs().max()) > 1e-3
    # the plain actor of the same seed is not: the symmetry comes from the construction
    plain, _, _ = make_actor_critic(t.obs_dim, t.action_dim, -3.25, 3.25, [64, 64], torch.float64)
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        p, pm = (plain(TensorDict({"observation": o}, [7]))["action"] for o in (x, xm))
    assert not torch.allclose(pm, p * torch.tensor(act_sign, dtype=torch.float64))


def test_mirrored_tanh_normal_actor_is_equivariant():
    t = task("dts")
    obs_sign, act_sign = t.mirror()
    actor, _, _ = make_actor_critic(t.obs_dim, t.action_dim, -3.25, 3.25, [64, 64], torch.float64,
                                    distribution="tanh_normal", init="default", mirror=(obs_sign, act_sign))
    x = torch.randn(7, t.obs_dim, dtype=torch.float64) * 3
    xm = x * torch.tensor(obs_sign, dtype=torch.float64)
    with torch.no_grad():
        out, outm = (actor.get_dist(TensorDict({"observation": o}, [7])) for o in (x, xm))
        a = torch.tensor([0.3, -1.2, 2.0, 0.1, -0.7, 1.5], dtype=torch.float64).expand(7, 6)
        lp, lpm = out.log_prob(a), outm.log_prob(a * torch.tensor(act_sign, dtype=torch.float64))
    assert torch.allclose(lp, lpm, rtol=1e-12, atol=1e-12)  # π(A a | M s) = π(a | s)


def test_a_mirrored_run_trains_resumes_and_plays_mirrored(tmp_path):
    cfg = tiny_cfg(total=32)
    cfg["ppo"]["mirror"] = True
    Trainer(cfg, tmp_path).train(progress=False)
    ck = ckpt_io.load(tmp_path)
    assert ck["config"]["ppo"]["mirror"] is True
    assert any(isinstance(m, Mirrored) for m in Trainer(cfg, tmp_path / "again").actor.modules())
    t = task("dts")
    policy = checkpoint_policy(t, ck)
    x = torch.randn(4, t.obs_dim, dtype=torch.float64)
    obs_sign, act_sign = (torch.tensor(s, dtype=torch.float64) for s in t.mirror())
    assert torch.allclose(policy(x * obs_sign), policy(x) * act_sign, atol=1e-6)


def test_mirror_is_refused_or_left_out_where_it_cannot_hold(tmp_path):
    with pytest.raises(ConfigError, match="ppo.mirror=true needs ppo.obs_norm_update=rollout .got step.; with "
                                          "obs_norm_update=step set ppo.mirror=false."):
        PPOConfig.from_dict({"mirror": True, "obs_norm_update": "step"})
    with pytest.raises(ConfigError, match="ppo.mirror='yes' is not valid: it must be true or false."):
        PPOConfig.from_dict({"mirror": "yes"})
    # a controller without the symmetry trains plain MLPs, and its checkpoint plays as it trained
    cfg = tiny_cfg(controller="cpg", total=16)
    cfg["ppo"]["mirror"] = True
    t = Trainer(cfg, tmp_path)
    assert not any(isinstance(m, Mirrored) for m in t.actor.modules())
    t.train(progress=False)
    cpg = build_task({"controller": {"name": "cpg"}, "num_envs": 2, "env": {"compile": False}})
    assert cpg.mirror() is None and checkpoint_policy(cpg, ckpt_io.load(tmp_path))(cpg.observation()).shape == (2, 6)


def test_cpg_trains_the_same_run_with_and_without_mirror(tmp_path):
    """cpg has no mirror symmetry, so the default recipe (ppo.mirror=true) and ppo=unmirrored train it alike: the
    same actor, critic and frames after two updates, bit for bit. Table I's CPG row of the recipe before is
    therefore also the new recipe's (results/tables_mirror_plan.txt)."""
    states = []
    for mirror in (True, False):
        cfg = tiny_cfg(controller="cpg", total=32)
        cfg["ppo"]["mirror"] = mirror
        Trainer(cfg, tmp_path / str(mirror)).train(progress=False)
        states.append(ckpt_io.load(tmp_path / str(mirror)))
    a, b = states
    assert a["frames"] == b["frames"] == 32
    for part in ("actor", "critic"):
        assert a[part].keys() == b[part].keys()
        for k in a[part]:
            assert torch.equal(a[part][k], b[part][k]), (part, k)
    # it trained: the actor moved from its initial weights (a third run, zero frames, is the start)
    t = Trainer(tiny_cfg(controller="cpg", total=32), tmp_path / "start")
    assert any(not torch.equal(v, a["actor"][k]) for k, v in t.actor.state_dict().items()
               if v.is_floating_point())
