"""The DTS neuron (equation (2), Algorithm 1) and the paper's examples: Fig. 3 (sine input), Fig. 2 (car, spring)."""

import math

import pytest
import torch

from spikingsoft.controllers.dts_examples import (
    FIG2,
    FIG2_CASES,
    FIG2_INITIAL_STATES,
    FIG3_C_Q,
    FIG3_DT,
    FIG3_TAU,
    cycle_stats,
    figure2_example,
    figure3_example,
    figure3_inputs,
    mass_spring_damper,
)
from spikingsoft.controllers.dts_neuron import dts_step, simulate

F64 = torch.float64


def test_three_steps_by_hand():
    # C_q = 2, dt/τ = 0.5, u_n = -1, u_p = 1, so the weighted input (dt/τ)·C_q·q is q itself; all numbers exact.
    #   k=1: q=0.75  u = (1-|0|)(1-0.5)·0     + 0.75 = 0.75   -1 <= 0.75 <= 1  -> o = 0
    #   k=2: q=0.75  u = (1-|0|)(1-0.5)·0.75  + 0.75 = 1.125  > u_p            -> o = -1
    #   k=3: q=-1.5  u = (1-|-1|)(1-0.5)·1.125 - 1.5 = -1.5   < u_n            -> o = +1
    # (without the reset step 3 would give 0.5625 - 1.5 = -0.9375 and no spike). The second column is the mirror.
    u_n, u_p = torch.tensor(-1.0, dtype=F64), torch.tensor(1.0, dtype=F64)
    u = torch.zeros(2, dtype=F64)
    o = torch.zeros(2, dtype=F64)
    expected = [(0.75, 0.0), (1.125, -1.0), (-1.5, 1.0)]
    for q, (u_k, o_k) in zip((0.75, 0.75, -1.5), expected):
        u, o = dts_step(u, o, torch.tensor([q, -q], dtype=F64), u_n, u_p, 2.0, 0.5)
        assert u.tolist() == [u_k, -u_k]
        assert o.tolist() == [o_k, -o_k]


def test_figure3_inputs():
    t, q, u_n, u_p = figure3_inputs()
    assert t.shape == q.shape == u_n.shape == u_p.shape == (2000,)
    assert t[1000].item() == pytest.approx(1.0) and t[1] - t[0] == pytest.approx(FIG3_DT)
    assert q.abs().max().item() == pytest.approx(1.0, abs=1e-5)
    assert (FIG3_DT / FIG3_TAU) * FIG3_C_Q == pytest.approx(0.1)  # weighted input 0.1·q: the thresholds' scale
    phases = ((slice(0, 1000), -0.1, 0.1), (slice(1000, 1500), 0.025, 0.125), (slice(1500, 2000), -0.125, -0.025))
    for sl, lo, hi in phases:
        assert (u_n[sl] == lo).all() and (u_p[sl] == hi).all()


def test_symmetric_phase_is_antisymmetric():
    t, q, u_n, u_p = figure3_inputs()
    sl = slice(0, 1000)  # u_n = -0.1, u_p = 0.1
    u, o = simulate(q[sl], u_n[sl], u_p[sl], FIG3_C_Q, FIG3_TAU, FIG3_DT)
    u_m, o_m = simulate(-q[sl], u_n[sl], u_p[sl], FIG3_C_Q, FIG3_TAU, FIG3_DT)
    assert torch.equal(u_m, -u) and torch.equal(o_m, -o)
    assert (o == 1).sum() > 50 and (o == -1).sum() > 50  # both signs fire: the check is not vacuous
    assert (o == 0).sum() > 100  # and the potential accumulates between spikes


def test_same_sign_phases():
    r = figure3_example()
    u, o, w = r["u"], r["o"], r["weighted"]
    # After any spike the leak term vanishes: u^k is exactly the weighted input (dt/τ)·C_q·q^k.
    fired = torch.zeros_like(o, dtype=torch.bool)
    fired[1:] = o[:-1] != 0
    assert fired[1000:1500].sum() > 300
    assert torch.equal(u[fired], w[fired])

    # 1-1.5 s (u_n = 0.025, u_p = 0.125). By hand: 0.1·sin(1.5π t) > 0.025 from t* = 4/3 + asin(0.25)/(1.5π)
    # = 1.38695 s, i.e. from step k* = 1387. Before it u = 0.1·q < u_n after every spike: +1 on every step.
    t_star = 4 / 3 + math.asin(0.25) / (1.5 * math.pi)
    k_star = math.ceil(t_star / FIG3_DT)
    assert k_star == 1387
    assert (o[1000:k_star] == 1).all()
    assert o[k_star] == 0 and not (o[k_star:1500] == 1).any()
    # Then u accumulates from 0.1·q ≈ 0.02502: 0.0502, 0.0757, 0.1013, 0.1271 > u_p at step 1391 -> first -1.
    assert torch.nonzero(o[k_star:1500] == -1)[0].item() + k_star == 1391
    # 1.5-2 s (u_n = -0.125, u_p = -0.025): the sine stays positive, 0.1·q > u_p, so -1 on every step.
    assert (o[1500:] == -1).all()
    assert torch.equal(u[1501:], w[1501:])


def test_mirror_phase_is_the_negative_of_the_same_sign_phase():
    t, q, _, _ = figure3_inputs()
    q2 = q[1000:1500]
    one = torch.ones_like(q2)
    u, o = simulate(q2, 0.025 * one, 0.125 * one, FIG3_C_Q, FIG3_TAU, FIG3_DT)
    u_m, o_m = simulate(-q2, -0.125 * one, -0.025 * one, FIG3_C_Q, FIG3_TAU, FIG3_DT)
    assert torch.equal(u_m, -u) and torch.equal(o_m, -o)
    assert (o_m == -1).sum() > 300 and (o_m == 1).any()


@pytest.mark.parametrize(
    "case, amp_tol, period_tol",
    # Tolerances from 200 random starts (see FIG2's docstring): amplitude -6/+0.3 % (b), -17/+15 % (c) of the
    # median; period ±2 % (b), -3/+2 % (c). At 0.5-2.5 s the amplitudes of these starts still differ 2-10 fold.
    [("b", 0.10, 0.05), ("c", 0.20, 0.05)],
)
def test_figure2_limit_cycle(case, amp_tol, period_tol):
    u_n, u_p = FIG2_CASES[case]
    starts = torch.tensor(FIG2_INITIAL_STATES[case], dtype=F64)
    x, v, o = mass_spring_damper(starts[:, 0], starts[:, 1], u_n, u_p, seconds=30.0, return_spikes=True)
    dt = FIG2.dt
    early_amp, _, _ = cycle_stats(x[500:2501], dt)
    amp, period, centre = cycle_stats(x[20000:], dt)
    med_a, med_p = amp.median(), period.median()

    # Converged: every start ends on the same band, in amplitude and in period ...
    assert ((amp - med_a).abs() <= amp_tol * med_a).all(), amp
    assert ((period - med_p).abs() <= period_tol * med_p).all(), period
    # ... which the early spread would fail by far.
    assert not ((early_amp - early_amp.median()).abs() <= amp_tol * early_amp.median()).all()
    assert (early_amp.max() - early_amp.min()) > 3 * (amp.max() - amp.min())

    # Self-sustained and non-trivial: ≥ 0.1 s (100 steps) per cycle, still spiking, a real excursion.
    assert (period > 0.1).all()
    spikes_per_cycle = (o[20000:-1] != 0).to(F64).mean(0) * period / dt
    assert (spikes_per_cycle > 10).all(), spikes_per_cycle
    if case == "b":
        x_switch = FIG2.reset_position(u_p)  # -1.25 m: above it the neuron pushes with -C_t on every step
        assert (x[20000:].amin(0) < x_switch).all() and (x[20000:].amax(0) > x_switch).all()
        assert (amp > 0.05).all()
    else:
        assert (centre.abs() < 0.1 * amp).all()
        assert (amp > 20 * FIG2.dead_zone(u_p)).all()
        # The starts near rest, (0.005, 0) and (0, 0.2) (an excursion of ~0.0055 m at ~37 rad/s), grow 5-fold or more.
        near_rest = (starts[:, 0].abs() <= 0.005) & (starts[:, 1].abs() <= 0.2)
        assert near_rest.sum() == 2 and (amp[near_rest] > 0.03).all()


def test_figure2_example_matches_simulator():
    """Fig. 2 c's trajectories are its six cars, each stepped on its own: the neuron (dts_step) reads x, then
    semi-implicit Euler of m·a = -k x - d v + C_t o, written out here one scalar step at a time."""
    x, v, starts = figure2_example("c", seconds=0.5)
    assert x.shape == v.shape == (501, len(FIG2_INITIAL_STATES["c"]))
    s, (u_n, u_p) = FIG2, FIG2_CASES["c"]
    for k, (x0, v0) in enumerate(FIG2_INITIAL_STATES["c"]):
        xk, vk = torch.tensor(x0, dtype=torch.float64), torch.tensor(v0, dtype=torch.float64)
        u, o = torch.zeros((), dtype=torch.float64), torch.zeros((), dtype=torch.float64)
        want = [float(xk)]
        for _ in range(500):
            u, o = dts_step(u, o, xk, u_n, u_p, s.c_q, s.dt / s.tau)
            vk = vk + s.dt * (s.c_t * o - s.k * xk - s.d * vk) / s.m
            xk = xk + s.dt * vk
            want.append(float(xk))
        torch.testing.assert_close(x[:, k], torch.tensor(want, dtype=torch.float64), rtol=1e-12, atol=1e-12)
    assert (x[:, 0] != x[0, 0]).any()  # the car at rest near the centre moves: the neuron drives it


def test_simulate_schedule_against_batched_inputs():
    """A per-step threshold schedule (T,) applies per step to every trajectory of a batched input (T, K)."""
    T = 3
    q = torch.tensor([[1.0, -1.0], [1.0, -1.0], [1.0, -1.0]], dtype=torch.float64)  # (T=3, K=2)
    u_n = torch.tensor([-0.5, 0.5, -0.5], dtype=torch.float64)
    u_p = torch.tensor([0.5, 0.7, 0.5], dtype=torch.float64)
    u, o = simulate(q, u_n, u_p, c_q=10.0, tau=0.1, dt=0.01)  # weighted input = ±1 each step
    # step 0: u = ±1 -> spikes -1 / +1; step 1: reset -> u = ±1, now 1 > 0.7 -> -1 and -1 < 0.5 -> +1
    assert o.tolist() == [[-1.0, 1.0], [-1.0, 1.0], [-1.0, 1.0]]
    with pytest.raises(ValueError, match="u_n must be 0-d or a schedule of 3 steps"):
        simulate(q, torch.zeros(T + 1), 0.5, 10.0, 0.1, 0.01)
