"""The torch snake against PyElastica 1.0.0 itself, in float64."""

import numpy as np
import pytest
import torch

from spikingsoft.physics.pyelastica_reference import ReferenceSnake, trajectory_states
from spikingsoft.physics import RodState, Snake, SnakeConfig, substep


def to_torch(st: dict) -> RodState:
    t = lambda a: torch.as_tensor(np.array(a), dtype=torch.float64)[..., None]
    return RodState(t(st["x"]), t(st["v"]), t(st["Q"]), t(st["w"]))


def max_errors(ours: RodState, ref: dict) -> dict:
    return {k: float(np.abs(getattr(ours, k)[..., 0].numpy() - ref[k]).max()) for k in ("x", "v", "Q", "w")}


def gamma_pattern(m):
    """A torque pattern that makes the snake crawl: alternating signs, switching every 0.5 s."""
    def f(t):
        sign = 1.0 if int(t / 0.5) % 2 == 0 else -1.0
        return 0.1 * sign * np.array([(-1.0) ** s for s in range(m)])
    return f


@pytest.mark.parametrize("segments,nodes", [(3, 3), (3, 6)])
def test_construction_matches(segments, nodes):
    ref = ReferenceSnake(segments=segments, nodes=nodes)
    rod = ref.rod
    sn = Snake(SnakeConfig(segments=segments, nodes=nodes))
    p = sn.params.rod
    np.testing.assert_array_equal(p.mass[:, 0].numpy(), rod.mass)
    np.testing.assert_array_equal(p.rest_lengths[:, 0].numpy(), rod.rest_lengths)
    np.testing.assert_array_equal(p.rest_voronoi_lengths[:, 0].numpy(), rod.rest_voronoi_lengths)
    np.testing.assert_array_equal(p.volume[:, 0].numpy(), rod.volume)
    J = rod.mass_second_moment_of_inertia
    np.testing.assert_array_equal(p.inertia[..., 0].numpy(), np.stack([J[i, i] for i in range(3)]))
    Jinv = rod.inv_mass_second_moment_of_inertia
    np.testing.assert_array_equal(p.inv_inertia[..., 0].numpy(), np.stack([Jinv[i, i] for i in range(3)]))
    for M, ours in ((rod.shear_matrix, p.shear), (rod.bend_matrix, p.bend)):
        off = M.copy()
        for i in range(3):
            off[i, i] = 0
        assert not off.any(), "PyElastica's matrices are diagonal"
        np.testing.assert_array_equal(ours[..., 0].numpy(), np.stack([M[i, i] for i in range(3)]))
    s0 = sn.initial_state(1)
    np.testing.assert_array_equal(s0.Q[..., 0].numpy(), rod.director_collection)
    np.testing.assert_array_equal(s0.x[..., 0].numpy(), rod.position_collection)
    assert sn.cfg.mu == pytest.approx(ref.mu[0] if np.ndim(ref.mu) else ref.mu)


@pytest.fixture(scope="module")
def ref_run():
    """States along a 3x3 PyElastica run with friction on and torques active, and the torques used."""
    ref = ReferenceSnake()
    f = gamma_pattern(3)
    states = trajectory_states(ref, steps=3000, every=50, gamma_fn=f)
    return ref, states, f


def one_step_both(ref: ReferenceSnake, sn: Snake, st: dict, gamma: np.ndarray):
    ref.set_state(st)
    ref.gamma[:] = gamma
    ref.step(1)
    ours = substep(to_torch(st), sn.params, torch.as_tensor(gamma, dtype=torch.float64)[:, None])
    return ours, ref.get_state()


def test_one_step_along_pyelastica_run(ref_run):
    ref, states, f = ref_run
    sn = Snake(SnakeConfig())
    worst = dict.fromkeys("xvQw", 0.0)
    for st in states:
        ours, nxt = one_step_both(ref, sn, st, f(st["t"] + 0.5e-3))
        for k, e in max_errors(ours, nxt).items():
            worst[k] = max(worst[k], e)
    # the run must really have moved and used friction for the comparison to mean something
    assert np.abs(states[-1]["x"] - states[0]["x"]).max() > 0.05
    assert max(worst.values()) <= 1e-12, worst


def test_one_step_from_perturbed_states(ref_run):
    ref, states, _ = ref_run
    sn = Snake(SnakeConfig())
    rng = np.random.default_rng(1)
    worst = 0.0
    for st in states[::6]:
        p = dict(st)
        p["x"] = st["x"] + rng.normal(0, 0.01, st["x"].shape)
        p["v"] = st["v"] + rng.normal(0, 0.05, st["v"].shape)
        p["w"] = st["w"] + rng.normal(0, 0.5, st["w"].shape)
        # a small rotation of every director keeps them orthonormal
        ang = rng.normal(0, 0.05, (3, st["Q"].shape[2]))
        Qp = np.empty_like(st["Q"])
        for k in range(ang.shape[1]):
            a = ang[:, k]
            K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
            th = np.linalg.norm(a)
            R = np.eye(3) + np.sin(th) / th * K + (1 - np.cos(th)) / th**2 * K @ K
            Qp[:, :, k] = st["Q"][:, :, k] @ R
        p["Q"] = Qp
        gamma = rng.uniform(-0.1, 0.1, 3)
        ours, nxt = one_step_both(ref, sn, p, gamma)
        worst = max(worst, max(max_errors(ours, nxt).values()))
    assert worst <= 1e-12


def travelling_wave(m):
    """A smooth travelling torque wave, 0.1 N·m, 1 Hz."""
    return lambda t: 0.1 * np.sin(2 * np.pi * t - np.arange(m) * 2 * np.pi / m)


def test_friction_off_long_run_agrees():
    """Gravity, torques and damping, no ground: 20,000 free-running steps agree to 1e-9.

    (Under abruptly switching torques the flailing rod is itself chaotic and ulp differences grow past 1e-9 after
    ~15,000 steps; the smooth wave keeps the comparison about the physics.)
    """
    ref = ReferenceSnake(friction=False)
    sn = Snake(SnakeConfig(friction=False))
    f = travelling_wave(3)
    s = sn.initial_state(1)
    steps = 20000
    for k in range(steps):
        gamma = f(ref.time + 0.5e-3)
        ref.gamma[:] = gamma
        ref.step(1)
        s = substep(s, sn.params, torch.as_tensor(gamma, dtype=torch.float64)[:, None])
    err = max_errors(s, ref.get_state())
    assert max(err.values()) <= 1e-9, err
    assert np.abs(ref.get_state()["w"]).max() > 0.01  # the torques really bent it
