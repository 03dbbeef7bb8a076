"""Batch independence, destruction containment, torque/deformation sign, float32 stability."""

import math

import pytest
import torch

from spikingsoft.errors import ConfigError
from spikingsoft.physics import RodState, Snake, SnakeConfig, guarded_substep, substep
from spikingsoft.physics.compiled import maybe_compiled
from spikingsoft.physics.demo import parse_size, run, square_wave_torques


def perturbed(snake: Snake, B: int, seed: int = 0) -> RodState:
    g = torch.Generator().manual_seed(seed)
    s = snake.initial_state(B)
    noise = lambda t, a: t + a * torch.randn(t.shape, generator=g, dtype=t.dtype)
    return RodState(noise(s.x, 0.01), noise(s.v, 0.05), s.Q, noise(s.w, 0.3))


def test_rods_stepped_together_equal_rods_stepped_alone():
    sn = Snake(SnakeConfig())
    B = 5
    s = perturbed(sn, B)
    gamma = torch.linspace(-0.1, 0.1, 3 * B, dtype=torch.float64).reshape(3, B)
    together = s
    for _ in range(30):
        together = substep(together, sn.params, gamma)
    for b in range(B):
        alone = RodState(*(t[..., b : b + 1] for t in s))
        for _ in range(30):
            alone = substep(alone, sn.params, gamma[:, b : b + 1])
        for a, t in zip(alone, together):
            assert torch.equal(a[..., 0], t[..., b])


def test_blown_up_rod_is_flagged_and_others_bit_identical():
    sn = Snake(SnakeConfig())
    B = 4
    s = perturbed(sn, B, seed=3)
    bad_v = s.v.clone()
    bad_v[:, 4, 2] = 1e4  # rod 2: one node flung away -> an element stretched far beyond 50%
    s_bad = RodState(s.x, bad_v, s.Q, s.w)
    gamma = torch.full((3, B), 0.1, dtype=torch.float64)
    d_ref = torch.zeros(B, dtype=torch.bool)
    d_bad = torch.zeros(B, dtype=torch.bool)
    ref, bad = s, s_bad
    for _ in range(20):
        ref, d_ref = guarded_substep(ref, sn.params, gamma, d_ref)
        bad, d_bad = guarded_substep(bad, sn.params, gamma, d_bad)
    assert d_bad.tolist() == [False, False, True, False]
    assert not d_ref.any()
    for a, b in zip(ref, bad):
        keep = torch.tensor([0, 1, 3])
        assert torch.equal(a[..., keep], b[..., keep])
        assert torch.isfinite(b).all()  # the destroyed rod is frozen at its last sound state


def test_nan_state_is_destroyed_and_contained():
    sn = Snake(SnakeConfig())
    s = sn.initial_state(3)
    w = s.w.clone()
    w[0, 0, 1] = float("nan")
    s = RodState(s.x, s.v, s.Q, w)
    d = torch.zeros(3, dtype=torch.bool)
    gamma = torch.zeros(3, 3, dtype=torch.float64)
    s, d = guarded_substep(s, sn.params, gamma, d)
    assert d.tolist() == [False, True, False]
    clean, _ = guarded_substep(sn.initial_state(3), sn.params, gamma, torch.zeros(3, dtype=torch.bool))
    for a, b in zip(s, clean):  # the other rods are bit-identical to a batch without the NaN
        assert torch.equal(a[..., 0], b[..., 0]) and torch.equal(a[..., 2], b[..., 2])
        assert torch.isfinite(a[..., 0]).all() and torch.isfinite(a[..., 2]).all()


@pytest.mark.parametrize("segment", [0, 1, 2])
def test_positive_torque_makes_positive_deformation(segment):
    sn = Snake(SnakeConfig())
    s = sn.initial_state(1)
    gamma = torch.zeros(3, 1, dtype=torch.float64)
    gamma[segment] = 0.1
    assert sn.deformation(s.x).abs().max() == 0.0  # a straight snake has d = 0 exactly
    for _ in range(100):
        s = substep(s, sn.params, gamma)
    d = sn.deformation(s.x)[:, 0]
    assert d[segment] > 1e-3


def test_deformation_is_the_turning_angle():
    """Hand-made bent segment: nodes on a polyline turning by 30 degrees at node 1."""
    sn = Snake(SnakeConfig(segments=1, nodes=3))
    x = torch.zeros(3, 4, 1, dtype=torch.float64)
    a = math.radians(30)
    # head at origin, body along -x; at node 1 the body bends by 30°
    x[:2, 1, 0] = torch.tensor([-1.0, 0.0])
    x[:2, 2, 0] = x[:2, 1, 0] + torch.tensor([-math.cos(a), math.sin(a)], dtype=torch.float64)
    d = sn.deformation(x)
    # heading from pi to pi - 30°: a clockwise turn about +z, which is what +Γ produces, so d = +30°
    assert d.item() == pytest.approx(a, rel=1e-12)
    x[1, 2, 0] *= -1  # the mirror image turns the other way
    assert sn.deformation(x).item() == pytest.approx(-a, rel=1e-12)


@pytest.mark.parametrize(
    "kw,needle",
    [(dict(nodes=0), "snake.nodes=0"), (dict(segments=2.5), "snake.segments=2.5"), (dict(nodes=2), "at least 3"),
     (dict(length=-1.0), "snake.length=-1.0"), (dict(dilatation_bounds=(1.2, 1.5)), "dilatation_bounds")],
)
def test_bad_snake_config_is_one_sentence(kw, needle):
    with pytest.raises(ConfigError, match=needle.replace(".", r"\.").replace("(", r"\(")):
        SnakeConfig(**kw)


def test_malformed_size():
    assert parse_size("5x3") == (5, 3)
    with pytest.raises(ConfigError, match="'3y3' is malformed"):
        parse_size("3y3")


def test_float32_stable_over_an_episode_and_close_to_float64():
    """50 s of the demo torques in float32 (compiled): no destruction; the mean crawl distance after 10 s
    agrees with float64 statistically (friction chaos decorrelates single trajectories). One thread: on 2 cores
    shared with other jobs, two threads made this test 19x slower (1049 s against 56 s idle, 2026-12-17)."""
    d32_10, destroyed10, _ = run(16, 10.0, "3x3", torch.float32, compile=True)
    d32_50, destroyed50, _ = run(16, 50.0, "3x3", torch.float32, compile=True)
    d64_10, destroyed64, _ = run(16, 10.0, "3x3", torch.float64, compile=False)
    assert not destroyed50.any() and not destroyed10.any() and not destroyed64.any()
    assert d64_10.mean() > 1.0  # the demo gait really crawls
    assert abs(d32_10.mean() - d64_10.mean()) < 0.15 * d64_10.mean()
    assert d32_50.mean() > 3 * d32_10.mean()  # it keeps moving for the whole episode


def test_square_wave_shape():
    """0.1·sign(sin(2π f t − 2π s/m + φ)) by hand at t = 0.1 s, f = 1 Hz, m = 3: the arguments 0.63, −1.47 and −3.56
    rad give +, −, +; a phase of π flips every sign."""
    t = square_wave_torques(0.1, torch.tensor([0.0, math.pi], dtype=torch.float64), 3)
    assert t.shape == (3, 2)
    assert t[:, 0].tolist() == [0.1, -0.1, 0.1] and t[:, 1].tolist() == [-0.1, 0.1, -0.1]
