"""External forcings: gravity on the nodes, and the snake's segment torques on elements."""

from __future__ import annotations

import torch
from torch import Tensor

from .linalg import matvec
from .rod import RodParams, RodState


def gravity(p: RodParams, g: tuple[float, float, float], like: Tensor) -> Tensor:
    """Nodal gravity forces m_k g, lab frame, (3, N+1, 1) (broadcasts over the batch); g in m/s²."""
    return like.new_tensor(g)[:, None, None] * p.mass


def torque_placement(segments: int, nodes: int, dtype=torch.float64, device="cpu") -> Tensor:
    """(m·n, m) matrix P with P[s·n, s] = +1 and P[s·n+n-1, s] = -1: element torques = P @ Γ.

    Γ acts on the segment's first element and -Γ on its last (PyElastica's torques live on elements).
    """
    P = torch.zeros(segments * nodes, segments, dtype=dtype, device=device)
    for s in range(segments):
        P[s * nodes, s] += 1.0
        P[s * nodes + nodes - 1, s] -= 1.0
    return P


def segment_torques(s: RodState, placement: Tensor, gamma: Tensor, axis: Tensor) -> Tensor:
    """Material-frame element torques (3, N, B) of lab torques Γ_s·axis applied per segment.

    gamma (m, B) in N·m; axis (3,) unit lab vector (the plane normal); placement from `torque_placement`.
    """
    per_element = placement @ gamma  # (N, B)
    return matvec(s.Q, axis[:, None, None] * per_element)
