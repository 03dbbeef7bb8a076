"""A batch of identical Cosserat rods: state, material parameters and straight-rod construction.

Follows PyElastica 1.0.0's `CosseratRod.straight_rod` (rod/factory_function.py: allocate) exactly, in float64 numpy,
then moves the arrays to torch. N elements, N+1 nodes, N-1 internal Voronoi points; batch last (see linalg).
Frames: positions, velocities and forces are lab-frame; angular velocities and torques are material-frame
(components along the element's directors d1, d2, d3, the rows of Q).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch
from torch import Tensor


class RodState(NamedTuple):
    """Dynamic state of B rods (batch last)."""

    x: Tensor
    """Node positions, lab frame, (3, N+1, B), m."""
    v: Tensor
    """Node velocities, lab frame, (3, N+1, B), m/s."""
    Q: Tensor
    """Element directors, (3, 3, N, B); row i is director d_i in lab coordinates, so Q maps lab -> material."""
    w: Tensor
    """Element angular velocities, material frame, (3, N, B), rad/s."""

    @staticmethod
    def where(mask: Tensor, a: "RodState", b: "RodState") -> "RodState":
        """Per rod: a where mask (B,) is True, else b."""
        return RodState(*(torch.where(mask, x, y) for x, y in zip(a, b)))

    @property
    def batch_size(self) -> int:
        return self.x.shape[-1]


class RodParams(NamedTuple):
    """Material and geometric constants shared by every rod of the batch; trailing dim 1 broadcasts over B."""

    mass: Tensor
    """Node masses (N+1, 1), kg; the end nodes carry half an element."""
    volume: Tensor
    """Element volumes (N, 1), constant (the radius follows from volume conservation)."""
    rest_lengths: Tensor
    """(N, 1), m."""
    rest_voronoi_lengths: Tensor
    """(N-1, 1), m."""
    inertia: Tensor
    """Diagonal of the mass second moment of inertia J, (3, N, 1): ρ l0 (I1, I2, I3)."""
    inv_inertia: Tensor
    """Diagonal of J⁻¹, (3, N, 1)."""
    shear: Tensor
    """Diagonal of the shear/stretch matrix S, (3, N, 1): (αc G A, αc G A, E A), αc = 27/28."""
    bend: Tensor
    """Diagonal of the bend/twist matrix B on Voronoi points, (3, N-1, 1): (E I1, E I2, G I3), length-weighted."""


@dataclass(frozen=True)
class RodGeometry:
    """What makes a straight rod (all SI)."""

    n_elements: int
    length: float
    radius: float
    density: float
    youngs_modulus: float
    shear_modulus: float
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    direction: tuple[float, float, float] = (-1.0, 0.0, 0.0)
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)


def straight_rod_arrays(g: RodGeometry) -> dict[str, np.ndarray]:
    """Float64 numpy arrays of a straight rod, computed as PyElastica 1.0.0's `allocate` computes them.

    Returns x (3,N+1), Q (3,3,N), mass (N+1), volume, rest_lengths (N), rest_voronoi_lengths (N-1),
    inertia, inv_inertia, shear (3,N) and bend (3,N-1) diagonals.
    """
    n = g.n_elements
    if n < 2:
        raise ValueError(f"a rod needs at least 2 elements, got {n}")
    direction = np.asarray(g.direction, dtype=np.float64)
    direction = direction / np.linalg.norm(direction)
    normal = np.asarray(g.normal, dtype=np.float64)
    normal = normal / np.linalg.norm(normal)
    start = np.asarray(g.start, dtype=np.float64)
    end = start + direction * g.length
    x = np.zeros((3, n + 1))
    for i in range(3):
        x[i] = np.linspace(start[i], end[i], n + 1)
    dx = x[:, 1:] - x[:, :-1]
    l0 = np.sqrt(dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2])
    t = dx / l0
    if np.abs(normal @ t).max() > 1e-8:
        raise ValueError("the rod's normal must be perpendicular to its direction")
    nrm = np.repeat(normal[:, None], n, axis=1)
    Q = np.zeros((3, 3, n))
    Q[0] = nrm
    Q[1] = np.stack(
        (t[1] * nrm[2] - t[2] * nrm[1], t[2] * nrm[0] - t[0] * nrm[2], t[0] * nrm[1] - t[1] * nrm[0])
    )
    Q[2] = t
    radius = np.full(n, float(g.radius))
    A0 = np.pi * radius * radius
    I1 = A0 * A0 / (4.0 * np.pi)
    I3 = 2.0 * I1
    I = np.stack((I1, I1, I3))  # (3, N)
    inertia = I * (g.density * l0)
    inv_inertia = 1.0 / inertia
    alpha_c = 27.0 / 28.0
    shear = np.stack((alpha_c * g.shear_modulus * A0, alpha_c * g.shear_modulus * A0, g.youngs_modulus * A0))
    bend_e = np.stack((g.youngs_modulus * I1, g.youngs_modulus * I1, g.shear_modulus * I3))
    bend = (bend_e[:, 1:] * l0[1:] + bend_e[:, :-1] * l0[:-1]) / (l0[1:] + l0[:-1])
    volume = np.pi * radius**2 * l0
    mass = np.zeros(n + 1)
    mass[:-1] += 0.5 * g.density * volume
    mass[1:] += 0.5 * g.density * volume
    rest_voronoi = 0.5 * (l0[1:] + l0[:-1])
    return dict(
        x=x, Q=Q, mass=mass, volume=volume, rest_lengths=l0, rest_voronoi_lengths=rest_voronoi,
        inertia=inertia, inv_inertia=inv_inertia, shear=shear, bend=bend,
    )


def straight_rod(
    g: RodGeometry, batch_size: int, dtype: torch.dtype = torch.float64, device: torch.device | str = "cpu"
) -> tuple[RodState, RodParams]:
    """B identical straight rods at rest, and their parameters, as torch tensors of the given dtype and device."""
    a = straight_rod_arrays(g)

    def t(arr: np.ndarray) -> Tensor:
        return torch.as_tensor(arr, dtype=dtype, device=device)

    params = RodParams(
        mass=t(a["mass"])[:, None],
        volume=t(a["volume"])[:, None],
        rest_lengths=t(a["rest_lengths"])[:, None],
        rest_voronoi_lengths=t(a["rest_voronoi_lengths"])[:, None],
        inertia=t(a["inertia"])[..., None],
        inv_inertia=t(a["inv_inertia"])[..., None],
        shear=t(a["shear"])[..., None],
        bend=t(a["bend"])[..., None],
    )
    state = rest_state(a, batch_size, dtype, device)
    return state, params


def rest_state(arrays: dict[str, np.ndarray], batch_size: int, dtype, device) -> RodState:
    """The straight rod at rest, repeated B times."""
    x = torch.as_tensor(arrays["x"], dtype=dtype, device=device)[..., None].repeat(1, 1, batch_size)
    Q = torch.as_tensor(arrays["Q"], dtype=dtype, device=device)[..., None].repeat(1, 1, 1, batch_size)
    n = Q.shape[2]
    return RodState(x=x, v=torch.zeros_like(x), Q=Q, w=torch.zeros(3, n, batch_size, dtype=dtype, device=device))
