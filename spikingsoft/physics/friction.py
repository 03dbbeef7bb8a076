"""Rod on a plane with anisotropic Coulomb friction (PyElastica 1.0.0 `RodPlaneContactWithAnisotropicFriction`,
`_contact_functions._calculate_contact_forces_rod_plane_with_anisotropic_friction`).

Per element: the plane cancels the push into it and adds a linear spring-damper on penetration; kinetic friction
acts along the in-plane axial direction â (coefficient forward for motion along +â, backward along -â) and the
rolling direction r̂ = â × n̂ (sideways coefficient, including the roll of the section), each switched on by
PyElastica's slip function; static friction follows, and is skipped when its coefficients are all zero (it is then
exactly zero). Forces are lab-frame at the nodes; torques material-frame on elements.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from .internal import Geometry
from .linalg import cross, dot, element_to_node, matTvec, matvec, node_to_element, norm
from .rod import RodParams, RodState


@dataclass(frozen=True)
class FrictionPlane:
    """The plane and its friction law (SI units)."""

    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    origin: tuple[float, float, float] = (0.0, 0.0, -0.25)
    k: float = 1.0
    """Penetration stiffness, N/m."""
    nu: float = 1e-6
    """Normal damping, N s/m."""
    kinetic_mu: tuple[float, float, float] = (1.0, 1e-4, 1.0)
    """Kinetic coefficients (forward, backward, sideways)."""
    static_mu: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Static coefficients (forward, backward, sideways)."""
    slip_velocity_tol: float = 1e-8
    surface_tol: float = 1e-4


def _slip(speed: Tensor, tol: float) -> Tensor:
    """PyElastica's slip function of a speed: 1 up to tol, falling linearly to 0 at 2·tol."""
    return torch.where(speed > tol, (1.0 - torch.clamp(speed / tol - 1.0, max=1.0)).abs(), torch.ones_like(speed))


def friction_plane(
    s: RodState, p: RodParams, g: Geometry, plane: FrictionPlane,
    internal_forces: Tensor, external_forces: Tensor, internal_torques: Tensor, external_torques: Tensor,
) -> tuple[Tensor, Tensor]:
    """Add the plane's response and friction; returns (external_forces (3,N+1,B), external_torques (3,N,B)).

    Reads external forces and torques as registered before it (gravity, segment torques): registration order
    matters, as in PyElastica.
    """
    like = s.x
    n_hat = like.new_tensor(plane.normal)[:, None, None]
    origin = like.new_tensor(plane.origin)[:, None, None]
    # (a) normal response
    element_forces = node_to_element(internal_forces + external_forces)
    f_n = dot(n_hat, element_forces)
    response = torch.where(f_n > 0, 0.0, -(n_hat * f_n))
    element_x = 0.5 * (s.x[:, :-1] + s.x[:, 1:])
    m = p.mass
    element_v = (m[1:] * s.v[:, 1:] + m[:-1] * s.v[:, :-1]) / (m[1:] + m[:-1])
    distance = dot(n_hat, element_x - origin) - g.radius
    penetration = torch.clamp(distance, max=0.0)
    total = response - plane.k * (n_hat * penetration) - plane.nu * (n_hat * dot(n_hat, element_v))
    contact = distance <= plane.surface_tol
    total = torch.where(contact, total, 0.0)
    N = norm(torch.where(contact, response, 0.0))
    # (b) kinetic friction
    t_perp = g.tangents - n_hat * dot(n_hat, g.tangents)
    axial = (1.0 / (norm(t_perp) + 1e-14)) * t_perp
    v_axial = dot(element_v, axial)
    v_axial_vec = v_axial * axial
    sign = torch.sign(v_axial)
    mu_f, mu_b, mu_s = plane.kinetic_mu
    kinetic_mu = 0.5 * (mu_f * (1 + sign) + mu_b * (1 - sign))
    tol = plane.slip_velocity_tol
    slip_axial = _slip(norm(v_axial_vec), tol)
    rolling = cross(axial, n_hat)
    arm = -n_hat * g.radius
    spin = matTvec(s.Q, cross(s.w, matvec(s.Q, arm)))
    v_roll = dot(element_v, rolling) + dot(spin, rolling)
    v_roll_vec = v_roll * rolling
    slip_roll = _slip(norm(v_roll_vec), tol)
    u = v_roll_vec + v_axial_vec
    u = u / norm(u + 1e-14)
    f_axial = -((1.0 - slip_axial) * kinetic_mu * N * dot(u, axial) * axial)
    f_roll = -((1.0 - slip_roll) * mu_s * N * dot(u, rolling) * rolling)
    f_axial = torch.where(contact, f_axial, 0.0)
    f_roll = torch.where(contact, f_roll, 0.0)
    external_forces = external_forces + element_to_node(total + f_axial + f_roll)
    external_torques = external_torques + matvec(s.Q, cross(arm, f_roll))
    # (c) static friction: exactly zero when every static coefficient is zero
    if any(c != 0.0 for c in plane.static_mu):
        ms_f, ms_b, ms_s = plane.static_mu
        element_forces = node_to_element(internal_forces + external_forces)
        f_a = dot(element_forces, axial)
        sign_a = torch.sign(f_a)
        static_mu = 0.5 * (ms_f * (1 + sign_a) + ms_b * (1 - sign_a))
        f_static_axial = -(torch.minimum(f_a.abs(), slip_axial * static_mu * N) * sign_a * axial)
        total_torques = matTvec(s.Q, internal_torques + external_torques)
        torque_axial = dot(total_torques, axial)
        f_r = dot(element_forces, rolling)
        noslip = -((g.radius * f_r - 2.0 * torque_axial) / 3.0 / g.radius)
        f_static_roll = torch.minimum(noslip.abs(), slip_roll * ms_s * N) * torch.sign(noslip) * rolling
        f_static_axial = torch.where(contact, f_static_axial, 0.0)
        f_static_roll = torch.where(contact, f_static_roll, 0.0)
        external_forces = external_forces + element_to_node(f_static_axial + f_static_roll)
        external_torques = external_torques + matvec(s.Q, cross(arm, f_static_roll))
    return external_forces, external_torques
