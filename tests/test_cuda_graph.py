"""The CUDA-graph inner loop: its static-buffer handling on any machine, its results on CUDA where present."""

import pytest
import torch

from spikingsoft.config import build_task
from spikingsoft.errors import ConfigError
from spikingsoft.fused.cuda_graph import GraphedLoop
from spikingsoft.loop_state import LoopState
from spikingsoft.task import _bound_step, control_substep


class ReplayByRerunning:
    """Stands in for a CUDA graph on the CPU: capture runs fn once and keeps its output tensors; replay runs fn
    again on the (refreshed) static inputs and writes the results into those same output tensors, as a replayed
    graph does."""

    def capture(self, fn):
        self.fn = fn
        self.out = fn()
        return self.out

    def replay(self):
        new = self.fn()
        for dst, src in zip(torch.utils._pytree.tree_leaves(self.out), torch.utils._pytree.tree_leaves(new)):
            dst.copy_(src)


def _setup(B=5, device="cpu"):
    task = build_task({"num_envs": B, "dtype": "float64", "device": device,
                       "env": {"compile": False, "kernel": "torch", "control_hz": 40.0}})
    g = torch.Generator(device=device).manual_seed(0)
    a = torch.rand(B, task.action_dim, generator=g, dtype=torch.float64, device=device) * 6.5 - 3.25
    z = torch.zeros(B, dtype=torch.float64, device=device)
    ls = LoopState(task.rod, task.ctrl, task.destroyed, task.reached, z, z.clone(), task.torque, z.clone(), z.clone())
    step = lambda ls, prep, target: _bound_step(control_substep, task.snake.params, task.snake, task.controller,
                                                0.25, True, ls, prep, target)
    return task, task.controller.prepare(a), ls, step


def test_graphed_loop_replays_with_new_inputs_and_returns_fresh_tensors():
    task, prep, ls, step = _setup()
    loop = GraphedLoop(step, capture_factory=ReplayByRerunning)
    eager = ls
    for _ in range(7):
        eager = step(eager, prep, task.target)
    first = loop.run(ls, prep, task.target, 7)
    x_before = ls.rod.x.clone()
    for a, b in zip(first.rod, eager.rod):
        assert torch.equal(a, b)
    second = loop.run(first, prep, task.target, 7)  # a replay from other inputs
    for _ in range(7):
        eager = step(eager, prep, task.target)
    for a, b in zip(second.rod, eager.rod):
        assert torch.equal(a, b)
    assert torch.equal(ls.rod.x, x_before)  # inputs untouched
    assert not torch.equal(first.rod.x, second.rod.x)  # the first result was not overwritten by the replay
    with pytest.raises(ValueError, match="changed from"):
        loop.run(ls._replace(active=torch.zeros(6, dtype=torch.float64)), prep, task.target, 7)


def test_cuda_graph_kernel_needs_cuda():
    with pytest.raises(ConfigError, match="env.kernel=cuda_graph needs device=cuda"):
        build_task({"num_envs": 2, "env": {"kernel": "cuda_graph"}})


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_graph_step_matches_eager_torch_on_cuda():
    cfg = {"num_envs": 64, "dtype": "float64", "device": "cuda", "env": {"control_hz": 40.0}}
    a = torch.rand(64, 6, generator=torch.Generator().manual_seed(1), dtype=torch.float64).cuda() * 6.5 - 3.25
    graphed = build_task({**cfg, "env": {**cfg["env"], "kernel": "auto"}})
    eager = build_task({**cfg, "env": {**cfg["env"], "kernel": "torch", "compile": False}})
    assert graphed.kernel == "cuda_graph"
    for _ in range(3):
        rg, re = graphed.step(a), eager.step(a)
        assert torch.allclose(rg.info["node_positions"], re.info["node_positions"], atol=1e-9, rtol=0)
        assert torch.equal(rg.terminated, re.terminated)
