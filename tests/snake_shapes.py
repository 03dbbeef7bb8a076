"""Test helpers about the snake's shape in an observation (obs[..., :nodes] are x_target - x_i, node 0 the head)."""

import numpy as np


def straight(obs, nodes=10, spacing=2 / 3):
    """A fresh snake lies straight along -x: all neighbouring nodes L/elements apart in x. The sizes' 2 m segments
    give 3x3 at L = 6 (10 nodes) and 1x3 at L = 2 (4 nodes) elements of 2/3 m."""
    return np.allclose(np.diff(obs[..., :nodes], axis=-1), spacing, rtol=0, atol=4e-6)  # float32 round-off, ~20 m


def mid_step_touch(task, gamma, reach=0.27):
    """A target that the head of a fresh snake, driven by the constant torques gamma (segments,) for one env step,
    enters mid-step. Returns (target (2,), head path (substeps + 1, 2), the first substep k* inside the task's
    success radius). The target lies `reach` m from the head along the step's net head motion."""
    import torch

    from spikingsoft.physics import substep

    s = task.snake.initial_state(1)
    heads = [s.x[:2, 0, 0].clone()]
    for _ in range(task.substeps):
        s = substep(s, task.snake.params, gamma[:, None])
        heads.append(s.x[:2, 0, 0].clone())
    heads = torch.stack(heads)
    direction = (heads[-1] - heads[0]) / (heads[-1] - heads[0]).norm()
    target = heads[0] + direction * reach
    k_star = int(torch.nonzero((heads - target).norm(dim=1) < task.cfg.success_radius)[0])
    return target, heads, k_star
