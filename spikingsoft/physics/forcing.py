"""External forcings: gravity on the nodes, and the snake's segment torques on elements."""

from __future__ import annotations

import torch
from torch import Tensor

from .linalg import dot, matvec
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


def segment_power(s: RodState, placement: Tensor, gamma: Tensor, axis: Tensor) -> Tensor:
    """(m, B) power, W, that each segment's couple (+Γ_s·axis on its first element, -Γ_s·axis on its last) does
    on the rod in state s: Γ_s (ω_first - ω_last)·axis, with ω the elements' angular velocities in the lab frame.

    It is the dot product of `segment_torques` with the material-frame angular velocity s.w, element by element,
    summed per segment. gamma (m, B) in N·m; axis (3,) unit lab vector; placement from `torque_placement`.
    """
    spin = dot(matvec(s.Q, axis[:, None, None]), s.w)  # (N, B) rad/s about the axis, lab frame
    return gamma * (placement.T @ spin)
