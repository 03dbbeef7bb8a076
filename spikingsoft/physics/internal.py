"""Internal elastic forces and torques of a Cosserat rod (PyElastica 1.0.0, rod/cosserat_rod.py).

Linear constitutive laws with zero rest strain and curvature: shear/stretch n = S σ, bend/twist τ = B κ.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from torch import Tensor

from .linalg import cross, difference, inv_rotate, matTvec, matvec, norm, trapezoid
from .rod import RodParams, RodState


class Geometry(NamedTuple):
    """Per-element geometry of the current state (what forcings and contacts also read)."""

    lengths: Tensor
    """(N, B), m (with PyElastica's +1e-14)."""
    tangents: Tensor
    """Unit tangents, lab frame, (3, N, B)."""
    radius: Tensor
    """(N, B), m: sqrt(V / (π l)), volume conserved."""
    dilatation: Tensor
    """e = l / l0, (N, B)."""


def geometry(x: Tensor, p: RodParams) -> Geometry:
    """Lengths, tangents, radii and dilatations from node positions x (3, N+1, B)."""
    dx = x[:, 1:] - x[:, :-1]
    lengths = norm(dx) + 1e-14
    tangents = dx / lengths
    radius = (p.volume / lengths / math.pi).sqrt()
    return Geometry(lengths, tangents, radius, lengths / p.rest_lengths)




def internal_forces_and_torques(s: RodState, p: RodParams, g: Geometry) -> tuple[Tensor, Tensor]:
    """Internal forces (3, N+1, B), lab frame, and internal torques (3, N, B), material frame."""
    e = g.dilatation
    voronoi_dilatation = 0.5 * (g.lengths[1:] + g.lengths[:-1]) / p.rest_voronoi_lengths
    # shear / stretch
    Qt = matvec(s.Q, g.tangents)  # tangent in the material frame
    sigma = e * Qt
    sigma = sigma - sigma.new_tensor([0.0, 0.0, 1.0])[:, None, None]
    stress = p.shear * sigma  # n, material frame
    forces = difference(matTvec(s.Q, stress) / e)
    # bend / twist
    kappa = inv_rotate(s.Q) / p.rest_voronoi_lengths
    couple = p.bend * kappa  # τ, material frame
    x, v = s.x, s.v
    r_dot_v = x[0] * v[0] + x[1] * v[1] + x[2] * v[2]
    r_plus_one_dot_v = x[0, 1:] * v[0, :-1] + x[1, 1:] * v[1, :-1] + x[2, 1:] * v[2, :-1]
    r_dot_v_plus_one = x[0, :-1] * v[0, 1:] + x[1, :-1] * v[1, 1:] + x[2, :-1] * v[2, 1:]
    dilatation_rate = (
        (r_dot_v[:-1] + r_dot_v[1:] - r_dot_v_plus_one - r_plus_one_dot_v) / g.lengths / p.rest_lengths
    )
    inv_cube = 1.0 / voronoi_dilatation**3
    bend_twist_2d = difference(couple * inv_cube)
    bend_twist_3d = trapezoid(cross(kappa, couple) * p.rest_voronoi_lengths * inv_cube)
    shear_stretch = cross(Qt, stress) * p.rest_lengths
    J_w_over_e = p.inertia * s.w / e
    lagrangian_transport = cross(J_w_over_e, s.w)
    unsteady_dilatation = J_w_over_e * dilatation_rate / e
    torques = bend_twist_2d + bend_twist_3d + shear_stretch + lagrangian_transport + unsteady_dilatation
    return forces, torques
