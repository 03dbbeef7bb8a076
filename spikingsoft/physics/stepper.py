"""One PositionVerlet substep of the batched snake, in PyElastica 1.0.0's exact order.

    1. half drift       x += dt/2 v,  Q = R(dt/2 ω) Q
    2. internal forces and torques (shear/stretch, bend/twist)
    3. external forcings in registration order: gravity, segment torques, then the friction plane
    4. kick             v += dt a,  ω += dt α,  a = F/m,  α = J⁻¹ T e
    5. damping          AnalyticalLinearDamper
    6. half drift

`substep` is a pure function of tensors (no Python state is mutated), so it can be compiled or captured.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

from .damping import dampen
from .forcing import segment_torques
from .friction import FrictionPlane, friction_plane
from .internal import geometry, internal_forces_and_torques
from .linalg import norm, rotate
from .rod import RodParams, RodState


class SimParams(NamedTuple):
    """Everything a substep needs besides the state and the segment torques."""

    rod: RodParams
    dt: float
    """Substep, s."""
    gravity_forces: Tensor
    """Nodal gravity m_k g, (3, N+1, 1), N; zeros to switch gravity off."""
    damp_v: float
    """exp(-c dt)."""
    damp_w: Tensor
    """exp(-c dt m_e J⁻¹), (3, N, 1)."""
    placement: Tensor
    """(N, m) map from segment torques to element torques (forcing.torque_placement)."""
    torque_axis: Tensor
    """(3,) lab axis of the segment torques (the plane normal)."""
    plane: FrictionPlane | None
    """The friction plane, or None for no ground."""
    dilatation_bounds: tuple[float, float]
    """An element stretched outside these bounds destroys its rod."""


def drift(s: RodState, h: float) -> RodState:
    """Kinematic half step of length h (s)."""
    return RodState(s.x + h * s.v, s.v, rotate(s.Q, s.w, h), s.w)


def substep(s: RodState, p: SimParams, gamma: Tensor) -> RodState:
    """Advance B rods by dt. s batch-last (see RodState); gamma (m, B), segment torques in N·m."""
    half = 0.5 * p.dt
    s = drift(s, half)
    g = geometry(s.x, p.rod)
    f_int, t_int = internal_forces_and_torques(s, p.rod, g)
    f_ext = p.gravity_forces.expand_as(f_int)
    t_ext = segment_torques(s, p.placement, gamma, p.torque_axis)
    if p.plane is not None:
        f_ext, t_ext = friction_plane(s, p.rod, g, p.plane, f_int, f_ext, t_int, t_ext)
    a = (f_int + f_ext) / p.rod.mass
    alpha = (p.rod.inv_inertia * (t_int + t_ext)) * g.dilatation
    v = s.v + p.dt * a
    w = s.w + p.dt * alpha
    v, w = dampen(v, w, g.dilatation, p.damp_v, p.damp_w)
    return drift(RodState(s.x, v, s.Q, w), half)


def is_destroyed(s: RodState, p: SimParams) -> Tensor:
    """(B,) bool: a non-finite state or an element dilatation outside `p.dilatation_bounds`."""
    lo, hi = p.dilatation_bounds
    e = (norm(s.x[:, 1:] - s.x[:, :-1]) + 1e-14) / p.rod.rest_lengths
    stretched_ok = ((e >= lo) & (e <= hi)).all(dim=0)  # NaN compares False
    total = s.v.sum((0, 1)) + s.w.sum((0, 1)) + s.Q.sum((0, 1, 2))  # inf - inf and NaN stay non-finite
    return ~(stretched_ok & torch.isfinite(total))


def guarded_substep(s: RodState, p: SimParams, gamma: Tensor, destroyed: Tensor) -> tuple[RodState, Tensor]:
    """`substep`, then flag destroyed rods (B,) and freeze each at its last sound state.

    A destroyed rod keeps the state it had before the step that broke it, so no NaN or absurd value ever leaves
    the simulator and the other rods of the batch are untouched (every operation is per rod).
    """
    new = substep(s, p, gamma)
    destroyed = destroyed | is_destroyed(new, p)
    return RodState.where(destroyed, s, new), destroyed
