"""The paper's soft snake: an m-segment, n-elements-per-segment Cosserat rod on a friction plane.

Conventions (README, "Where the paper is vague"): ground is the x-y plane, normal +z, gravity -z; the contact
plane passes through (0, 0, -r), so the resting centreline lies at z = 0. The snake starts straight, node 0 (the
head) at the origin, body along -x (PyElastica direction (-1,0,0), normal (0,0,1)). Segment s is elements
s·n ... s·n+n-1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from ..errors import ConfigError
from ..settings import from_dict, whole_number
from .damping import damping_factors
from .forcing import gravity, torque_placement
from .friction import FrictionPlane
from .rod import RodGeometry, RodState, rest_state, straight_rod_arrays, straight_rod
from .stepper import SimParams


@dataclass(frozen=True)
class SnakeConfig:
    """Every physical constant of the snake (SI units); the Hydra `snake` group fills it."""

    segments: int = 3
    """m, number of segments (one neuron/torque each)."""
    nodes: int = 3
    """n, elements per segment (the paper's 'nodes'); m·n elements, m·n+1 nodes."""
    length: float = 3.0
    """Body length L, m (the paper does not give it). This bare default is the physics tests'; the sizes of
    `conf/snake/` set 2 m per segment (3x3: L = 6), the project's reading (results/length/README.md)."""
    radius: float = 0.25
    density: float = 1.0
    youngs_modulus: float = 50.0
    poisson_ratio: float = 0.5
    """G = E / (1 + ν), as PyElastica's snake example computes it."""
    damping: float = 2e-3
    """AnalyticalLinearDamper damping_constant, 1/s."""
    dt: float = 1e-3
    gravity: float = 9.80665
    """|g|, m/s², acting along -z."""
    friction: bool = True
    froude: float = 0.1
    period: float = 1.0
    """T in μ = L / (T² |g| Fr)."""
    kinetic_mu_ratios: tuple[float, float, float] = (1.0, 1e-4, 1.0)
    """[forward, backward, sideways] kinetic coefficients in units of μ."""
    static_mu: tuple[float, float, float] = (0.0, 0.0, 0.0)
    plane_k: float = 1.0
    plane_nu: float = 1e-6
    slip_velocity_tol: float = 1e-8
    dilatation_bounds: tuple[float, float] = (0.5, 1.5)
    """Destruction when an element's l/l0 leaves this interval."""

    def __post_init__(self) -> None:
        for name in ("segments", "nodes"):
            whole_number(getattr(self, name), f"snake.{name}", 1)
        if self.nodes < 3:
            raise ConfigError(
                f"snake.nodes={self.nodes} is too small: the deformation angle needs at least 3 elements per "
                "segment (the paper's sizes are 1x3, 3x3, 5x3 and 3x6)."
            )
        for name in ("length", "radius", "density", "youngs_modulus", "dt", "period", "froude"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"snake.{name}={value!r} is not valid: it must be a positive number.")
        for name in ("damping", "gravity", "plane_k", "plane_nu"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"snake.{name}={value!r} is not valid: it must be a number >= 0.")
        for name in ("kinetic_mu_ratios", "static_mu"):
            if not all(math.isfinite(v) and v >= 0 for v in getattr(self, name)):
                raise ConfigError(f"snake.{name}={list(getattr(self, name))} is not valid: friction coefficients "
                                  "must be >= 0 ([forward, backward, sideways]).")
        if not -1.0 < self.poisson_ratio <= 0.5:
            raise ConfigError(f"snake.poisson_ratio={self.poisson_ratio} is not valid: it must lie in (-1, 0.5].")
        lo, hi = self.dilatation_bounds
        if not 0 < lo < 1 < hi:
            raise ConfigError(
                f"snake.dilatation_bounds={list(self.dilatation_bounds)} is not valid: it needs 0 < low < 1 < high."
            )

    @classmethod
    def from_dict(cls, d: dict) -> "SnakeConfig":
        """Build from a plain dict (e.g. a Hydra node); unknown keys are refused by name."""
        return from_dict(cls, d, "snake", ignore=("name",))

    @property
    def n_elements(self) -> int:
        return self.segments * self.nodes

    @property
    def name(self) -> str:
        return f"{self.segments}x{self.nodes}"

    @property
    def shear_modulus(self) -> float:
        return self.youngs_modulus / (1.0 + self.poisson_ratio)

    @property
    def mu(self) -> float:
        """Friction scale μ = L / (T² |g| Fr)."""
        return self.length / (self.period**2 * self.gravity * self.froude)

    def geometry(self) -> RodGeometry:
        return RodGeometry(
            n_elements=self.n_elements, length=self.length, radius=self.radius, density=self.density,
            youngs_modulus=self.youngs_modulus, shear_modulus=self.shear_modulus,
        )

    def plane(self) -> FrictionPlane | None:
        if not self.friction:
            return None
        return FrictionPlane(
            normal=(0.0, 0.0, 1.0), origin=(0.0, 0.0, -self.radius), k=self.plane_k, nu=self.plane_nu,
            kinetic_mu=tuple(r * self.mu for r in self.kinetic_mu_ratios), static_mu=tuple(self.static_mu),
            slip_velocity_tol=self.slip_velocity_tol,
        )


class Snake:
    """A built snake: its substep parameters on a device/dtype, the rest state, and its readouts.

    Readouts take a batch-last RodState and return batch-first-free tensors of shape (·, B).
    """

    def __init__(self, cfg: SnakeConfig, dtype: torch.dtype = torch.float64, device: torch.device | str = "cpu"):
        self.cfg = cfg
        self.dtype = dtype
        self.device = torch.device(device)
        self._arrays = straight_rod_arrays(cfg.geometry())
        _, rod = straight_rod(cfg.geometry(), 1, dtype, device)
        like = rod.mass
        damp_v, damp_w = damping_factors(rod, cfg.damping, cfg.dt)
        self.params = SimParams(
            rod=rod,
            dt=cfg.dt,
            gravity_forces=gravity(rod, (0.0, 0.0, -cfg.gravity), like),
            damp_v=damp_v,
            damp_w=damp_w,
            placement=torque_placement(cfg.segments, cfg.nodes, dtype, device),
            torque_axis=like.new_tensor([0.0, 0.0, 1.0]),
            plane=cfg.plane(),
            dilatation_bounds=tuple(cfg.dilatation_bounds),
        )
        n = cfg.nodes
        starts = torch.arange(cfg.segments, device=device) * n
        self._deform_nodes = (starts, starts + n // 3, starts + (2 * n) // 3)

    @property
    def segments(self) -> int:
        return self.cfg.segments

    @property
    def n_nodes(self) -> int:
        return self.cfg.n_elements + 1

    def initial_state(self, batch_size: int) -> RodState:
        """B straight snakes at rest, head at the origin, body along -x."""
        return rest_state(self._arrays, batch_size, self.dtype, self.device)

    def deformation(self, x: Tensor) -> Tensor:
        """Segment deformation d (m, B), rad, from node positions x (3, N+1, B).

        The signed in-plane turning angle at node s·n + n/3 between nodes s·n, s·n + n/3, s·n + 2n/3. Its sign
        is the one a positive segment torque produces (+Γ on a straight segment makes d > 0): with the head at
        node 0 and +Γ·ẑ on the first element, the segment turns clockwise about +z seen from node 0, which is a
        negative counter-clockwise turning angle, so d = -atan2((u1 × u2)·ẑ, u1·u2) with u = in-plane edges.
        """
        i0, i1, i2 = self._deform_nodes
        p0, p1, p2 = x[:2, i0], x[:2, i1], x[:2, i2]
        u1, u2 = p1 - p0, p2 - p1
        cross_z = u1[0] * u2[1] - u1[1] * u2[0]
        return -torch.atan2(cross_z, u1[0] * u2[0] + u1[1] * u2[1])

    @staticmethod
    def head(x: Tensor) -> Tensor:
        """Head (node 0) position in the plane, (2, B)."""
        return x[:2, 0]
