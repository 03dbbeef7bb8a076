"""Batch-last small linear algebra for Cosserat rods.

Layout (batch last, so vector instructions run across rods):
- a field of 3-vectors is a tensor of shape (3, K, B): component, node/element, rod;
- a field of 3x3 matrices is (3, 3, K, B): row, column, element, rod.

Every kernel spells out its sums term by term in PyElastica's order (j = 0, 1, 2), so that float64 results
agree with PyElastica's numba loops to the last bit or so.
"""

from __future__ import annotations

import torch
from torch import Tensor


def matvec(Q: Tensor, v: Tensor) -> Tensor:
    """(Q v)_i = sum_j Q_ij v_j. Q (3,3,K,B), v (3,K,B) -> (3,K,B). Lab -> material when Q holds directors."""
    return Q[:, 0] * v[0] + Q[:, 1] * v[1] + Q[:, 2] * v[2]


def matTvec(Q: Tensor, v: Tensor) -> Tensor:
    """(Q^T v)_j = sum_i Q_ij v_i. Q (3,3,K,B), v (3,K,B) -> (3,K,B). Material -> lab when Q holds directors."""
    return Q[0] * v[0] + Q[1] * v[1] + Q[2] * v[2]


def cross(a: Tensor, b: Tensor) -> Tensor:
    """Cross product along the first dimension; shapes broadcast, (3, ...) -> (3, ...)."""
    return torch.stack(
        (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])
    )


def dot(a: Tensor, b: Tensor) -> Tensor:
    """Dot product along the first dimension: (3, ...) x (3, ...) -> (...)."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def norm(a: Tensor) -> Tensor:
    """Euclidean norm along the first dimension: (3, ...) -> (...)."""
    return torch.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def difference(a: Tensor) -> Tensor:
    """PyElastica's two-point difference Δʰ: (3, M, B) -> (3, M+1, B) = [a0, a1-a0, ..., -a_{M-1}]."""
    return torch.cat((a[:, :1], a[:, 1:] - a[:, :-1], -a[:, -1:]), dim=1)


def trapezoid(a: Tensor) -> Tensor:
    """PyElastica's trapezoidal quadrature Aʰ: (3, M, B) -> (3, M+1, B) = ½[a0, a0+a1, ..., a_{M-1}]."""
    return 0.5 * torch.cat((a[:, :1], a[:, 1:] + a[:, :-1], a[:, -1:]), dim=1)


def node_to_element(f: Tensor) -> Tensor:
    """Nodal forces or masses onto elements, the end nodes counted whole: (3, N+1, B) -> (3, N, B)."""
    fe = 0.5 * (f[:, :-1] + f[:, 1:])
    return torch.cat((fe[:, :1] + 0.5 * f[:, :1], fe[:, 1:-1], fe[:, -1:] + 0.5 * f[:, -1:]), dim=1)


def element_to_node(f: Tensor) -> Tensor:
    """Spread an element force half to each of its nodes: (3, N, B) -> (3, N+1, B)."""
    zero = torch.zeros_like(f[:, :1])
    return torch.cat((zero, 0.5 * f), dim=1) + torch.cat((0.5 * f, zero), dim=1)


def rotate(Q: Tensor, omega: Tensor, scale: float) -> Tensor:
    """Turn directors by the material-frame angular velocity: R(scale·ω) Q (Rodrigues, PyElastica's `_rotate`).

    Q (3,3,N,B), omega (3,N,B), scale a time in s. This is exp(-scale [ω]x) Q, i.e. Q̇ = -[ω]x Q.
    """
    theta = norm(omega)
    u = omega / (theta + 1e-14)
    theta = theta * scale
    s = torch.sin(theta)
    c = 1.0 - torch.cos(theta)
    u0, u1, u2 = u[0], u[1], u[2]
    R00 = 1.0 - c * (u1 * u1 + u2 * u2)
    R11 = 1.0 - c * (u0 * u0 + u2 * u2)
    R22 = 1.0 - c * (u0 * u0 + u1 * u1)
    R01 = s * u2 + c * u0 * u1
    R10 = -s * u2 + c * u0 * u1
    R02 = -s * u1 + c * u0 * u2
    R20 = s * u1 + c * u0 * u2
    R12 = s * u0 + c * u1 * u2
    R21 = -s * u0 + c * u1 * u2
    rows = (
        R00 * Q[0] + R01 * Q[1] + R02 * Q[2],
        R10 * Q[0] + R11 * Q[1] + R12 * Q[2],
        R20 * Q[0] + R21 * Q[1] + R22 * Q[2],
    )
    return torch.stack(rows)


def inv_rotate(Q: Tensor) -> Tensor:
    """Rotation vector taking element k's directors to element k+1's (PyElastica's `_inv_rotate`).

    Q (3,3,N,B) -> (3,N-1,B), in the material frame; divided by the rest Voronoi length it is the curvature κ.
    """
    a, b = Q[..., 1:, :], Q[..., :-1, :]  # Q_{k+1}, Q_k

    def rowdot(i: int, j: int) -> Tensor:  # (Q_{k+1} Q_k^T)_{ij}
        return a[i, 0] * b[j, 0] + a[i, 1] * b[j, 1] + a[i, 2] * b[j, 2]

    vec = torch.stack((rowdot(2, 1) - rowdot(1, 2), rowdot(0, 2) - rowdot(2, 0), rowdot(1, 0) - rowdot(0, 1)))
    trace = (rowdot(0, 0) + rowdot(1, 1)) + rowdot(2, 2)
    trace = trace.clamp(-1.0, 3.0)
    theta = torch.arccos(0.5 * trace - 0.5) + 1e-14
    return vec * (-0.5 * theta / torch.sin(theta))
