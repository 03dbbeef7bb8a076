"""Each controller's torques on hand-made states."""

import pytest
import torch

from spikingsoft.controllers import CPGController, DTSController, TorqueController, make_controller
from spikingsoft.errors import ConfigError

f64 = torch.float64


def test_dts_prepare_and_torques_by_hand():
    c = DTSController(segments=2, dt=1e-3)  # C_q 5, C_t 0.1, tau 0.1 -> dt/tau = 0.01
    # action (mu_0, sigma_0, mu_1, sigma_1); sigma's sign does not matter
    prep = c.prepare(torch.tensor([[0.1, -0.2, 5.0, 0.5]], dtype=f64))
    u_n, u_p = prep
    assert u_n[:, 0].tolist() == pytest.approx([-0.1, 2.75])  # mu_1 clipped to 3.25
    assert u_p[:, 0].tolist() == pytest.approx([0.3, 3.75])
    u = torch.tensor([[0.2], [1.0]], dtype=f64)
    o = torch.tensor([[0.0], [1.0]], dtype=f64)
    d = torch.tensor([[8.0], [0.4]], dtype=f64)
    gamma, (u1, o1) = c.torques((u, o), prep, d)
    # segment 0: u = 0.99*0.2 + 0.01*5*8 = 0.598 > u_p 0.3 -> spike -1, torque -0.1
    # segment 1: it spiked last step, so u = 0.01*5*0.4 = 0.02 < u_n 2.75 -> spike +1, torque +0.1
    assert u1[:, 0].tolist() == pytest.approx([0.598, 0.02])
    assert o1[:, 0].tolist() == [-1.0, 1.0]
    assert gamma[:, 0].tolist() == pytest.approx([-0.1, 0.1])
    assert c.observation((u1, o1))[0].tolist() == pytest.approx([0.598, 0.02])


def test_dts_silent_between_thresholds():
    c = DTSController(segments=1, dt=1e-3)
    prep = c.prepare(torch.tensor([[0.0, 0.5]], dtype=f64))
    gamma, (u, o) = c.torques(c.init_state(1, torch.zeros((), dtype=f64)), prep, torch.tensor([[1.0]], dtype=f64))
    assert u.item() == pytest.approx(0.05) and o.item() == 0.0 and gamma.item() == 0.0


def test_torque_controller_clips_and_holds():
    c = TorqueController(segments=3, dt=1e-3, torque_limit=0.1)
    prep = c.prepare(torch.tensor([[0.05, -0.3, 0.2], [0.0, 0.01, -0.01]], dtype=f64))
    gamma, state = c.torques((), prep, None)
    assert gamma.shape == (3, 2)
    assert gamma[:, 0].tolist() == pytest.approx([0.05, -0.1, 0.1])
    assert gamma[:, 1].tolist() == pytest.approx([0.0, 0.01, -0.01])
    assert c.obs_dim == 0 and state == ()


def test_cpg_one_euler_step_by_hand():
    c = CPGController(segments=2, dt=1e-3)
    # x_e, x_f, y_e, y_f per segment
    state = tuple(torch.tensor(v, dtype=f64)[:, None] for v in ([0.5, 0.2], [0.1, -0.3], [0.05, 0.0], [0.0, 0.1]))
    prep = c.prepare(torch.tensor([[1.0, 0.5, 2.0, 0.0]], dtype=f64))  # tonic (u_e, u_f) per segment, 2.0 -> 1.5
    gamma, (xe, xf, ye, yf) = c.torques(state, prep, None)
    a, b, tr, ta, A, ct = 2.18, 10.05, 0.56, 1.76, 2.30, 0.1
    w_ahead, w_behind, h = 9.13, 0.73, 1e-3
    ze, zf = [0.5, 0.2], [0.1, 0.0]
    # segment 0: no segment ahead; behind it, segment 1 (z_e 0.2, z_f 0)
    dxe0 = (-0.5 - a * 0.1 - b * 0.05 - w_behind * 0.2 + 1.0) / tr
    dxf0 = (-0.1 - a * 0.5 - b * 0.0 - w_behind * 0.0 + 0.5) / tr
    # segment 1: ahead is segment 0 (z_e 0.5, z_f 0.1); nothing behind
    dxe1 = (-0.2 - a * 0.0 - b * 0.0 - w_ahead * 0.5 + 1.5) / tr
    dxf1 = (0.3 - a * 0.2 - b * 0.1 - w_ahead * 0.1 + 0.0) / tr
    assert xe[:, 0].tolist() == pytest.approx([0.5 + h * dxe0, 0.2 + h * dxe1], rel=1e-12)
    assert xf[:, 0].tolist() == pytest.approx([0.1 + h * dxf0, -0.3 + h * dxf1], rel=1e-12)
    assert ye[:, 0].tolist() == pytest.approx([0.05 + h * (0.5 - 0.05) / ta, 0.0 + h * 0.2 / ta], rel=1e-12)
    assert yf[:, 0].tolist() == pytest.approx([0.0 + h * 0.1 / ta, 0.1 + h * (0.0 - 0.1) / ta], rel=1e-12)
    assert gamma[:, 0].tolist() == pytest.approx([ct * A * (ze[0] - zf[0]), ct * A * (ze[1] - zf[1])])


def test_cpg_oscillates_with_equal_tonic_inputs():
    c = CPGController(segments=3, dt=1e-3)
    state = c.init_state(1, torch.zeros((), dtype=f64))
    prep = c.prepare(torch.ones(1, 6, dtype=f64))
    gammas = []
    for _ in range(12000):
        g, state = c.torques(state, prep, None)
        gammas.append(g[:, 0])
    g = torch.stack(gammas)[4000:]
    assert (g > 0.01).any(0).all() and (g < -0.01).any(0).all()  # every segment swings both ways
    assert g.abs().max() <= 0.1  # within the C_t budget
    assert 0.05 < (g == 0).double().mean() < 0.5  # silent while both neurons of a pair are inactive


@pytest.mark.parametrize(
    "name,params,needle",
    [("lif", {}, "unknown controller 'lif'; accepted: dts, torque, cpg"),
     ("dts", {"tau": 1e-4}, r"controller\.tau=0\.0001"),
     ("dts", {"bound": -1.0}, r"controller\.bound=-1\.0"),
     ("dts", {"c_q": -1}, r"^controller\.c_q=-1 is not valid: the input gain must be positive \(the paper's is 5\)\.$"),
     ("dts", {"c_q": 0.0}, r"^controller\.c_q=0\.0 is not valid"),
     ("dts", {"thresholds": 2}, r"unknown controller=dts setting\(s\) \[.thresholds.\]"),
     ("torque", {"torque_limit": 0.0}, r"controller\.torque_limit=0\.0")],
)
def test_bad_controller_config(name, params, needle):
    with pytest.raises(ConfigError, match=needle):
        make_controller(name, 3, 1e-3, **params)
