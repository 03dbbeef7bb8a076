"""PyElastica's `AnalyticalLinearDamper(damping_constant=c, time_step=dt)`: exact exponential decay of rates."""

from __future__ import annotations

import math

from torch import Tensor

from .rod import RodParams


def damping_factors(p: RodParams, damping_constant: float, dt: float) -> tuple[float, Tensor]:
    """(translational factor exp(-c dt), rotational base exp(-c dt m_e J⁻¹_ii) of shape (3, N, 1)).

    m_e is the element mass from the nodal masses, the end nodes counted whole (PyElastica's protocol).
    """
    m = p.mass[:, 0]
    element_mass = 0.5 * (m[1:] + m[:-1])
    element_mass = element_mass.clone()
    element_mass[0] += 0.5 * m[0]
    element_mass[-1] += 0.5 * m[-1]
    rot = (-damping_constant * dt * element_mass[None, :, None] * p.inv_inertia).exp()
    return math.exp(-damping_constant * dt), rot


def dampen(v: Tensor, w: Tensor, e: Tensor, translational: float, rotational: Tensor) -> tuple[Tensor, Tensor]:
    """v *= exp(-c dt); ω *= rotational ** e (e the dilatation, (N, B))."""
    return v * translational, w * rotational**e
