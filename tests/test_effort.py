"""The effort figures: mean |torque|, the torques' work and the spike count, against PyElastica and by hand."""

import numpy as np
import pytest
import torch

from spikingsoft.config import build_task
from spikingsoft.evaluation import run_episodes
from spikingsoft.fused import FusedLoop
from spikingsoft.loop_state import LoopState
from spikingsoft.physics.pyelastica_reference import ReferenceSnake
from spikingsoft.task import control_substep

from test_physics_pyelastica import gamma_pattern, to_torch

FAR = torch.tensor([[100.0], [100.0]], dtype=torch.float64)


def reference_work(ref: ReferenceSnake, gammas: list[np.ndarray]) -> tuple[float, float]:
    """(sum of |Γ_s| over substeps and segments, sum over substeps and segments of |Γ_s (ω_first - ω_last)_z| dt),
    stepping PyElastica's snake with the given torques, one substep each; ω in the lab frame at each substep's end
    (Q^T w with PyElastica's directors and material-frame ω)."""
    n, effort, work = ref.nodes, 0.0, 0.0
    for gamma in gammas:
        ref.gamma[:] = gamma
        ref.step(1)
        s = ref.get_state()
        spin_z = np.einsum("ik,ik->k", s["Q"][:, 2, :], s["w"])  # (N,) lab z-component of each element's ω
        for seg, g in enumerate(gamma):
            work += abs(g * (spin_z[seg * n] - spin_z[seg * n + n - 1])) * ref.dt
            effort += abs(g)
    return effort, work


@pytest.mark.parametrize("kernel", ["fused", "torch"])
def test_work_of_the_torques_agrees_with_pyelastica(kernel):
    """A 3x3 snake driven by an alternating torque pattern for 1.5 s: the loop's accumulated work equals the work
    computed from PyElastica's own trajectory to 1e-9 (relative). Without the friction plane, whose slip threshold
    lets round-off grow into a different trajectory after ~0.2 s (the physics tests compare single substeps with
    friction, long runs without)."""
    f = gamma_pattern(3)
    steps = 1500
    gammas = [f((k + 0.5) * 1e-3) for k in range(steps)]
    ref = ReferenceSnake(friction=False)
    start = to_torch(ref.get_state())
    want_effort, want_work = reference_work(ref, gammas)
    task = build_task({"controller": {"name": "torque"}, "dtype": "float64", "num_envs": 1,
                       "env": {"compile": False, "kernel": "torch"}, "snake": {"friction": False}})
    z = torch.zeros(1, dtype=torch.float64)
    ls = LoopState(start, (), torch.zeros(1, dtype=torch.bool), torch.zeros(1, dtype=torch.bool), z, z,
                   torch.zeros(3, 1, dtype=torch.float64), z, z)
    fl = FusedLoop(task.snake, task.controller, task.cfg.success_radius)
    for gamma in gammas:
        prep = (torch.as_tensor(gamma)[:, None],)
        if kernel == "fused":
            ls = fl.run(ls, prep, FAR, 1)
        else:
            ls = control_substep(ls, prep, FAR, task.snake.params, task.snake, task.controller, 0.25)
    assert want_work > 1e-3  # the snake moved: the torques did work
    assert float(ls.effort) == pytest.approx(want_effort, rel=1e-12) == 0.1 * 3 * steps
    assert float(ls.work) == pytest.approx(want_work, rel=1e-9)


def test_work_is_zero_without_torque_and_only_counts_played_substeps():
    """No torque: no work. A snake frozen at its touch stops adding effort and work."""
    task = build_task({"controller": {"name": "torque"}, "dtype": "float64", "num_envs": 2,
                       "env": {"compile": False, "time_limit": 1.0}})
    task.reset(targets=FAR.expand(2, 2).clone())
    r = task.step(torch.tensor([[0.0, 0.0, 0.0], [0.1, -0.1, 0.05]], dtype=torch.float64))
    assert r.info["effort"][0] == 0.0 and r.info["work"][0] == 0.0
    assert float(r.info["effort"][1]) == pytest.approx(0.25 * task.substeps, rel=1e-12)
    assert float(r.info["work"][1]) > 0.0
    task.reached[1] = True  # frozen from now on (the touch ends the episode)
    r = task.step(torch.tensor([[0.0, 0.0, 0.0], [0.1, -0.1, 0.05]], dtype=torch.float64))
    assert r.info["effort"][1] == 0.0 and r.info["work"][1] == 0.0 and r.info["active_substeps"][1] == 0.0


def test_dts_episode_counts_its_spikes():
    """DTS: each spike is a torque of ±C_t, so spikes = C_t-normalised effort = the non-silent (substep, segment)
    pairs; a torque controller's episodes have no spike count."""
    task = build_task({"controller": {"name": "dts"}, "dtype": "float64", "num_envs": 3,
                       "env": {"compile": False, "time_limit": 2.0}})
    g = torch.Generator().manual_seed(3)
    actions = torch.rand(3, task.action_dim, generator=g, dtype=torch.float64) * 6.5 - 3.25
    actions[0] = 0.0  # thresholds at 0 on a straight snake: d = 0 = u, the neuron never fires
    eps = run_episodes(task, lambda obs: actions, FAR.expand(2, 3).clone() * 0.1)
    pairs = 2.0 * 1000 * 3  # 2 s of 1 ms substeps, 3 segments (no touch, no destruction: every substep played)
    assert not eps.success.any() and not eps.destroyed.any()
    np.testing.assert_allclose(eps.spikes, pairs * (1 - eps.silence), atol=1e-6)
    np.testing.assert_allclose(eps.torque_mean, 0.1 * eps.spikes / pairs, rtol=1e-12)
    assert eps.spikes[0] == 0 and eps.work[0] == 0 and eps.spikes[1:].min() > 0 and eps.work[1:].min() > 0
    m = eps.metrics()
    assert m["spikes_mean"] == pytest.approx(eps.spikes.mean()) and m["work_mean"] == pytest.approx(eps.work.mean())
    torque = build_task({"controller": {"name": "torque"}, "dtype": "float64", "num_envs": 1,
                         "env": {"compile": False, "time_limit": 1.0}})
    e2 = run_episodes(torque, lambda obs: torch.full((1, 3), 0.05, dtype=torch.float64), FAR.clone())
    assert e2.spikes is None and "spikes_mean" not in e2.metrics()
    assert e2.torque_mean[0] == pytest.approx(0.05, rel=1e-12)  # a constant action: its own |Γ|
