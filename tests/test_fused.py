"""The fused C++ inner loop against the torch reference (`task.control_substep`) and against PyElastica itself."""

import numpy as np
import pytest
import torch

from spikingsoft.config import build_task
from spikingsoft.errors import ConfigError
from spikingsoft.fused import FusedLoop, unsupported_reason
from spikingsoft.physics import RodState
from spikingsoft.physics.pyelastica_reference import ReferenceSnake, trajectory_states
from spikingsoft.loop_state import LoopState
from spikingsoft.task import control_substep

from test_physics_pyelastica import gamma_pattern, max_errors, to_torch, travelling_wave


def make(controller="dts", dtype="float64", B=37, snake=(3, 3), friction=True, seed=0):
    """A task, its controller's prep for random actions, and a perturbed LoopState in which env 0 is on its target
    (reaches in the first substep) and env 1 is already destroyed."""
    task = build_task({"controller": {"name": controller}, "snake": {"segments": snake[0], "nodes": snake[1],
                       "friction": friction}, "dtype": dtype, "num_envs": B, "env": {"compile": False}})
    g = torch.Generator().manual_seed(seed)
    lo, hi = task.controller.action_bounds
    prep = task.controller.prepare(lo + (hi - lo) * torch.rand(B, task.action_dim, generator=g, dtype=task.dtype))
    noise = lambda t, a: t + a * torch.randn(t.shape, generator=g, dtype=task.dtype)
    rod = task.rod._replace(v=noise(task.rod.v, 0.05), w=noise(task.rod.w, 0.3))
    target = task.target.clone()
    target[:, 0] = torch.tensor([-0.05, 0.0])
    destroyed = task.destroyed.clone()
    destroyed[1] = True
    z = torch.zeros(B, dtype=task.dtype)
    return task, prep, target, LoopState(rod, task.ctrl, destroyed, task.reached, z, z.clone(), task.torque, z.clone(),
                                                z.clone())


def reference(task, ls, prep, target, k, freeze_reached=True):
    for _ in range(k):
        ls = control_substep(ls, prep, target, task.snake.params, task.snake, task.controller,
                             task.cfg.success_radius, freeze_reached)
    return ls


def assert_close(ref: LoopState, out: LoopState, tol: float):
    for name, a, b in zip(RodState._fields, ref.rod, out.rod):
        assert float((a - b).abs().max()) <= tol, name
    for a, b in zip(ref.ctrl, out.ctrl):
        assert float((a - b).abs().max()) <= tol * 100
    assert torch.equal(ref.destroyed, out.destroyed) and torch.equal(ref.reached, out.reached)
    assert torch.equal(ref.active, out.active) and torch.equal(ref.silent, out.silent)
    assert torch.equal(ref.torque, out.torque)
    for name in ("effort", "work"):  # sums over segments: the order of the additions may differ
        a, b = getattr(ref, name), getattr(out, name)
        assert float(a.abs().max()) > 0 and float((a - b).abs().max()) <= tol * 10 * float(a.abs().max()), name


@pytest.mark.parametrize("controller", ["dts", "torque", "cpg"])
@pytest.mark.parametrize("snake", [(3, 3), (1, 3), (3, 6), (5, 3)])
def test_fused_substeps_equal_torch_substeps_float64(controller, snake):
    task, prep, target, ls = make(controller, snake=snake)
    out = FusedLoop(task.snake, task.controller, task.cfg.success_radius).run(ls, prep, target, 20)
    ref = reference(task, ls, prep, target, 20)
    assert_close(ref, out, 1e-12)
    assert bool(out.reached[0]) and bool(out.destroyed[1]) and float(out.active[0]) == 1.0
    assert float(out.active[2]) == 20.0
    # and the inputs were not touched
    assert torch.equal(ls.rod.x, make(controller, snake=snake)[3].rod.x)


@pytest.mark.parametrize("controller", ["dts", "torque"])
def test_fused_without_freezing_at_the_touch_equals_torch(controller):
    """end_at_touch=False (training episodes that go on after a touch): the touching snake keeps moving."""
    task, prep, target, ls = make(controller)
    out = FusedLoop(task.snake, task.controller, task.cfg.success_radius, freeze_reached=False).run(
        ls, prep, target, 20)
    ref = reference(task, ls, prep, target, 20, freeze_reached=False)
    assert_close(ref, out, 1e-12)
    frozen = reference(task, ls, prep, target, 20)
    assert bool(out.reached[0]) and float(out.active[0]) == 20.0 and float(frozen.active[0]) == 1.0
    assert float((out.rod.x[..., 0] - frozen.rod.x[..., 0]).abs().max()) > 1e-6
    assert torch.equal(out.rod.x[..., 1], ls.rod.x[..., 1])  # the destroyed snake still stays put


@pytest.mark.parametrize("controller", ["dts", "cpg"])
def test_fused_float32_agrees_with_torch_float32(controller):
    task, prep, target, ls = make(controller, dtype="float32")
    out = FusedLoop(task.snake, task.controller, task.cfg.success_radius).run(ls, prep, target, 10)
    ref = reference(task, ls, prep, target, 10)
    assert_close(ref, out, 2e-5)


def test_one_fused_call_of_k_substeps_equals_k_calls_of_one():
    task, prep, target, ls = make("dts", B=19)
    fl = FusedLoop(task.snake, task.controller, task.cfg.success_radius)
    once = fl.run(ls, prep, target, 30)
    step = ls
    for _ in range(30):
        step = fl.run(step, prep, target, 1)
    for a, b in zip((*once.rod, *once.ctrl, once.active, once.silent), (*step.rod, *step.ctrl, step.active, step.silent)):
        assert torch.equal(a, b)
    for a, b in zip((once.effort, once.work), (step.effort, step.work)):  # sums, grouped differently
        assert float((a - b).abs().max()) <= 1e-12 * float(a.abs().max())


def test_threads_and_batch_position_do_not_change_a_rod():
    """Each rod's result is bit-identical whether it is stepped in a batch of 37 with 2 threads or alone."""
    task, prep, target, ls = make("dts", B=37)
    fl = FusedLoop(task.snake, task.controller, task.cfg.success_radius)
    together = fl.run(ls, prep, target, 50, threads=2)
    for b in (2, 16, 36):
        pick = lambda t: t[..., b : b + 1].contiguous()
        alone_ls = LoopState(RodState(*(pick(t) for t in ls.rod)), tuple(pick(t) for t in ls.ctrl), pick(ls.destroyed),
                             pick(ls.reached), pick(ls.active), pick(ls.silent), pick(ls.torque),
                             pick(ls.effort), pick(ls.work))
        task1 = build_task({"controller": {"name": "dts"}, "dtype": "float64", "num_envs": 1, "env": {"compile": False}})
        alone = FusedLoop(task1.snake, task1.controller, 0.25).run(
            alone_ls, tuple(pick(t) for t in prep), pick(target), 50, threads=1)
        for a, t in zip(alone.rod, together.rod):
            assert torch.equal(a[..., 0], t[..., b])


def test_blown_up_rod_is_destroyed_and_contained():
    task, prep, target, ls = make("torque", B=4)
    fl = FusedLoop(task.snake, task.controller, task.cfg.success_radius)
    ok = fl.run(ls, prep, target, 20)
    v = ls.rod.v.clone()
    v[:, 4, 2] = 1e4  # rod 2: a node flung away
    w = ls.rod.w.clone()
    w[0, 3, 3] = float("nan")  # rod 3: a NaN
    bad = fl.run(ls._replace(rod=ls.rod._replace(v=v, w=w)), prep, target, 20)
    assert bad.destroyed.tolist() == [False, True, True, True]
    # the others are untouched to the last bit or so: Sleef's vector sin/cos switch to their large-argument path
    # for the whole SIMD group when one lane's angle is huge, which may move a neighbour's result by one ulp
    for a, b in zip(ok.rod, bad.rod):
        assert float((a[..., :2] - b[..., :2]).abs().max()) <= 1e-15
    assert torch.isfinite(bad.rod.x).all()
    assert float(bad.active[2]) == 1.0  # destroyed in its first substep (counted, as in the torch loop), then frozen


def test_fused_one_step_along_pyelastica_run():
    """From 60 states of a PyElastica 3x3 run with friction and torques: one fused substep agrees to 1e-12."""
    ref = ReferenceSnake()
    f = gamma_pattern(3)
    states = trajectory_states(ref, steps=3000, every=50, gamma_fn=f)
    task = build_task({"controller": {"name": "torque"}, "dtype": "float64", "num_envs": 1, "env": {"compile": False}})
    fl = FusedLoop(task.snake, task.controller, task.cfg.success_radius)
    far = torch.tensor([[100.0], [100.0]], dtype=torch.float64)
    worst = 0.0
    for st in states:
        gamma = f(st["t"] + 0.5e-3)
        ref.set_state(st)
        ref.gamma[:] = gamma
        ref.step(1)
        z = torch.zeros(1, dtype=torch.float64)
        ls = LoopState(to_torch(st), (), torch.zeros(1, dtype=torch.bool), torch.zeros(1, dtype=torch.bool), z, z,
                       torch.zeros(3, 1, dtype=torch.float64), z, z)
        out = fl.run(ls, (torch.as_tensor(gamma)[:, None],), far, 1)
        worst = max(worst, max(max_errors(out.rod, ref.get_state()).values()))
    assert np.abs(states[-1]["x"] - states[0]["x"]).max() > 0.05
    assert worst <= 1e-12


def test_fused_friction_off_long_run_agrees_with_pyelastica():
    ref = ReferenceSnake(friction=False)
    task = build_task({"controller": {"name": "torque"}, "dtype": "float64", "num_envs": 1, "env": {"compile": False},
                       "snake": {"friction": False}})
    fl = FusedLoop(task.snake, task.controller, task.cfg.success_radius)
    f = travelling_wave(3)
    z = torch.zeros(1, dtype=torch.float64)
    ls = LoopState(task.snake.initial_state(1), (), torch.zeros(1, dtype=torch.bool), torch.zeros(1, dtype=torch.bool),
                   z, z, torch.zeros(3, 1, dtype=torch.float64), z, z)
    far = torch.tensor([[100.0], [100.0]], dtype=torch.float64)
    for _ in range(20000):
        gamma = f(ref.time + 0.5e-3)
        ref.gamma[:] = gamma
        ref.step(1)
        ls = fl.run(ls, (torch.as_tensor(gamma)[:, None],), far, 1)
    err = max_errors(ls.rod, ref.get_state())
    assert max(err.values()) <= 1e-9, err
    assert np.abs(ref.get_state()["w"]).max() > 0.01


def test_task_kernel_choice_and_errors():
    task = build_task({"num_envs": 4})
    assert task.kernel == "fused"
    assert build_task({"num_envs": 4, "env": {"kernel": "torch"}}).kernel == "torch"
    with pytest.raises(ConfigError,
                       match=r"env.kernel=.cuda. is not valid; accepted: auto, fused, cuda_graph, torch\."):
        build_task({"num_envs": 4, "env": {"kernel": "cuda"}})
    static = {"num_envs": 4, "snake": {"static_mu": [0.1, 0.1, 0.1]}}
    assert build_task(static).kernel == "torch"  # auto falls back
    with pytest.raises(ConfigError, match="env.kernel=fused cannot run: static friction is not fused"):
        build_task({**static, "env": {"kernel": "fused"}})
    t = build_task({"num_envs": 4})
    assert unsupported_reason(t.snake, t.controller) is None


def test_fused_and_torch_tasks_agree_over_an_env_step_prefix():
    """The task's step on the fused kernel matches the torch kernel (eager) in its readouts, over 25 substeps."""
    cfg = {"num_envs": 8, "dtype": "float64", "env": {"compile": False, "control_hz": 40.0}}
    a = torch.rand(8, 6, generator=torch.Generator().manual_seed(2), dtype=torch.float64) * 6.5 - 3.25
    outs = []
    for kernel in ("fused", "torch"):
        task = build_task({**cfg, "env": {**cfg["env"], "kernel": kernel}})
        outs.append(task.step(a))
    for key in ("head_distance", "node_positions", "membrane", "silence", "active_substeps"):
        assert torch.allclose(outs[0].info[key], outs[1].info[key], atol=1e-12, rtol=0), key
    assert torch.equal(outs[0].reward, outs[1].reward) or torch.allclose(outs[0].reward, outs[1].reward, atol=1e-10)


def test_fused_loop_does_not_import_the_task():
    """The shared state type lives below both, so the fused loop loads without `spikingsoft.task` (no cycle)."""
    import subprocess
    import sys

    code = ("import sys, spikingsoft.fused.loop, spikingsoft.fused.cuda_graph; "
            "print(sorted(m for m in sys.modules if m.startswith('spikingsoft.task')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
