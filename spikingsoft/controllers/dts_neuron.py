"""The Double Threshold Spiking (DTS) neuron, discrete form (the paper's equation (2) and Algorithm 1).

    u^k = (1 - |o^{k-1}|) (1 - dt/τ) u^{k-1} + (dt/τ) C_q q^k
    o^k = -1 if u^k > u_p,  +1 if u^k < u_n,  else 0
    Γ^k = C_t o^k

A spike resets the potential: after a spike the leak term is dropped and u restarts from the weighted input.
With u_n < 0 < u_p the neuron fires when the input drives u past a threshold ("triggers"); with both thresholds of
one sign it fires every step until the input itself crosses the nearer threshold ("stops").
All tensors broadcast (any shape, e.g. (m, B)); pure functions, compile-friendly.
"""

from __future__ import annotations

from torch import Tensor
import torch


def dts_step(u: Tensor, o: Tensor, q: Tensor, u_n: Tensor, u_p: Tensor, c_q: float, dt_over_tau: float
             ) -> tuple[Tensor, Tensor]:
    """One neuron update: (u^{k-1}, o^{k-1}, q^k, thresholds) -> (u^k, o^k). o takes values in {-1, 0, +1}."""
    u = (1.0 - o.abs()) * (1.0 - dt_over_tau) * u + dt_over_tau * c_q * q
    o = torch.where(u > u_p, -1.0, torch.where(u < u_n, 1.0, 0.0)).to(u.dtype)
    return u, o


def thresholds(mu: Tensor, sigma: Tensor) -> tuple[Tensor, Tensor]:
    """(u_n, u_p) = (μ - |σ|, μ + |σ|) from the agent's mean and interval."""
    return mu - sigma.abs(), mu + sigma.abs()


def simulate(q: Tensor, u_n: Tensor | float, u_p: Tensor | float, c_q: float, tau: float, dt: float
             ) -> tuple[Tensor, Tensor]:
    """Run a neuron from rest (u = 0, o = 0) over an input sequence q (T, ...).

    u_n, u_p: a constant (0-d) or a per-step schedule whose first dimension is time (T, ...), broadcastable to q.
    Returns u and o of q's shape.
    """
    u_n, u_p = torch.as_tensor(u_n, dtype=q.dtype), torch.as_tensor(u_p, dtype=q.dtype)
    for name, th in (("u_n", u_n), ("u_p", u_p)):
        if th.ndim and th.shape[0] != q.shape[0]:
            raise ValueError(f"{name} must be 0-d or a schedule of {q.shape[0]} steps, got shape {tuple(th.shape)}")
    u = torch.zeros_like(q[0])
    o = torch.zeros_like(q[0])
    us, os_ = [], []
    for k in range(q.shape[0]):
        lo = u_n[k] if u_n.ndim else u_n
        hi = u_p[k] if u_p.ndim else u_p
        if lo.ndim and lo.ndim < u.ndim:  # a per-step threshold (T,) against batched inputs (T, K)
            lo = lo.reshape(*lo.shape, *([1] * (u.ndim - lo.ndim)))
        if hi.ndim and hi.ndim < u.ndim:
            hi = hi.reshape(*hi.shape, *([1] * (u.ndim - hi.ndim)))
        u, o = dts_step(u, o, q[k], lo, hi, c_q, dt / tau)
        us.append(u)
        os_.append(o)
    return torch.stack(us), torch.stack(os_)
