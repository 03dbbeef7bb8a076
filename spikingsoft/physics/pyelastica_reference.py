"""Reference soft snake built and stepped with PyElastica 1.0.0's own code.

Our batched torch port is tested and benchmarked against this. It needs the
`test` extra (``pip install -e '.[test]'``: pyelastica==1.0.0); nothing else in
the package imports it. Everything is numpy float64.

The snake is one ``CosseratRod.straight_rod``. It has ``m = segments``
segments of ``n = nodes`` elements each, so ``N = m*n`` elements and ``N+1``
nodes. The rod starts at the origin and points along -x. Its normal (d1) is
+z. The shear modulus is ``G = E / (1 + poisson_ratio)``, the convention of
PyElastica's ContinuumSnakeCase example.

The simulator has the Forcing, Contact, Damping and CallBacks mixins. Its
operators are registered in this order, and PyElastica runs them in this
order every step (at the mid-step time t+dt/2):

1. ``GravityForces(acc_gravity=(0, 0, -9.80665))``. Left out if
   ``gravity=False``.
2. ``_SegmentTorques``: for each segment s, ``+Q_i @ (gamma[s] z)`` is added
   to the first element i = s*n and ``-Q_j @ (gamma[s] z)`` to the last
   element j = s*n+n-1. It reads ``ReferenceSnake.gamma`` live, so you can
   set gamma between steps.
3. If ``friction=True``: an ``ea.Plane`` with origin (0, 0, -radius) and
   normal +z, and ``RodPlaneContactWithAnisotropicFriction`` with k, nu,
   slip_velocity_tol, static mu = 0 and
   kinetic mu = ``kinetic_mu * L / (T**2 * 9.80665 * Fr)``.
4. Damping: ``AnalyticalLinearDamper(damping_constant=damping,
   time_step=dt)``. This is the (deprecated) single-constant protocol.

One step is ``ea.PositionVerlet().step(sim, time, dt)``, which returns the new
time. It does: half drift, internal forces, forcings and contact (in the order
above), kick, damping, half drift, and then it zeroes
``external_forces`` and ``external_torques``. So ``set_state`` followed by
``step`` is a clean one-step map of (x, v, Q, w, t).

Frames: ``external_forces`` / ``velocity_collection`` / ``position_collection``
are lab frame, one column per node, shape (3, N+1). ``external_torques`` and
``omega_collection`` are material frame, one column per element, shape
(3, N). ``director_collection[:, :, k]`` has rows d1, d2, d3 (lab
coordinates), so ``Q @ v_lab`` gives material components.

After ``finalize()`` the rod's arrays are views into a
``MemoryBlockCosseratRod``. ``set_state`` writes into them in place
(``arr[...] = value``). Rebinding an attribute would detach it from the
block, and the stepper would silently ignore it.

Slow first use: numba compiles PyElastica's kernels on first use. That takes
about a minute cold, and about a second with a warm numba on-disk cache
(``NUMBA_CACHE_DIR``).
"""

from __future__ import annotations

import numpy as np
import elastica as ea

GRAVITY = 9.80665


class _SnakeSimulator(
    ea.BaseSystemCollection, ea.Forcing, ea.Contact, ea.Damping, ea.CallBacks
):
    pass


class _SegmentTorques(ea.NoForces):
    """Equal and opposite torques +-gamma[s]*z_hat (lab frame) at the two end
    elements of each segment. They are converted to the material frame with Q."""

    def __init__(self, gamma: np.ndarray, nodes: int) -> None:
        super().__init__()
        self.gamma = gamma  # shared, mutable reference owned by ReferenceSnake
        m = len(gamma)
        self.first = np.arange(m) * nodes  # element i = s*n
        self.last = self.first + nodes - 1  # element j = s*n + n - 1

    def apply_torques(self, system, time: np.float64 = np.float64(0.0)) -> None:
        # Q[:, :, i] @ (g * z_hat) == g * Q[:, 2, i] exactly (the other terms are 0*x).
        Qz = system.director_collection[:, 2, :]
        system.external_torques[:, self.first] += Qz[:, self.first] * self.gamma
        system.external_torques[:, self.last] -= Qz[:, self.last] * self.gamma


class ReferenceSnake:
    """PyElastica 1.0.0 snake: ``segments`` x ``nodes`` elements; see the module docstring."""

    def __init__(
        self,
        segments: int = 3,
        nodes: int = 3,
        length: float = 3.0,
        radius: float = 0.25,
        density: float = 1.0,
        youngs_modulus: float = 50.0,
        poisson_ratio: float = 0.5,
        damping: float = 2e-3,
        dt: float = 1e-3,
        friction: bool = True,
        gravity: bool = True,
        froude: float = 0.1,
        period: float = 1.0,
        kinetic_mu=(1.0, 1e-4, 1.0),
        plane_k: float = 1.0,
        plane_nu: float = 1e-6,
        slip_tol: float = 1e-8,
    ) -> None:
        self.segments, self.nodes, self.dt = segments, nodes, float(dt)
        self.n_elem = segments * nodes
        self._gamma = np.zeros(segments)  # shared with _SegmentTorques; never rebound
        self.time = 0.0
        self.mu = length / (period**2 * GRAVITY * froude)

        self.sim = sim = _SnakeSimulator()
        self.rod = rod = ea.CosseratRod.straight_rod(
            self.n_elem,
            np.zeros(3),
            np.array([-1.0, 0.0, 0.0]),  # fresh arrays: straight_rod normalises in place
            np.array([0.0, 0.0, 1.0]),
            length,
            radius,
            density,
            youngs_modulus=youngs_modulus,
            shear_modulus=youngs_modulus / (1.0 + poisson_ratio),
        )
        sim.append(rod)
        if gravity:
            sim.add_forcing_to(rod).using(
                ea.GravityForces, acc_gravity=np.array([0.0, 0.0, -GRAVITY])
            )
        sim.add_forcing_to(rod).using(_SegmentTorques, gamma=self._gamma, nodes=nodes)
        if friction:
            self.plane = ea.Plane(
                plane_origin=np.array([0.0, 0.0, -radius]),
                plane_normal=np.array([0.0, 0.0, 1.0]),
            )
            sim.append(self.plane)
            sim.detect_contact_between(rod, self.plane).using(
                ea.RodPlaneContactWithAnisotropicFriction,
                k=plane_k,
                nu=plane_nu,
                slip_velocity_tol=slip_tol,
                static_mu_array=np.zeros(3),
                kinetic_mu_array=np.asarray(kinetic_mu, dtype=np.float64) * self.mu,
            )
        # damping_constant= is the deprecated-but-silent single-constant protocol in 1.0.0.
        sim.dampen(rod).using(
            ea.AnalyticalLinearDamper, damping_constant=damping, time_step=self.dt
        )
        sim.finalize()
        self.stepper = ea.PositionVerlet()

    @property
    def gamma(self) -> np.ndarray:
        """Segment torques, shape (m,). Assigning to ``ref.gamma`` copies into the shared array."""
        return self._gamma

    @gamma.setter
    def gamma(self, value) -> None:
        self._gamma[...] = value

    def step(self, n: int = 1) -> None:
        """Advance ``n`` PositionVerlet steps of ``dt``. The current ``self.gamma`` is used."""
        t = np.float64(self.time)
        for _ in range(n):
            t = self.stepper.step(self.sim, t, self.dt)
        self.time = float(t)

    def get_state(self) -> dict:
        r = self.rod
        return {
            "x": r.position_collection.copy(),
            "v": r.velocity_collection.copy(),
            "Q": r.director_collection.copy(),
            "w": r.omega_collection.copy(),
            "t": float(self.time),
        }

    def set_state(self, state: dict) -> None:
        """Write the state into the rod's memory-block views in place. 't' is optional."""
        r = self.rod
        r.position_collection[...] = state["x"]
        r.velocity_collection[...] = state["v"]
        r.director_collection[...] = state["Q"]
        r.omega_collection[...] = state["w"]
        if "t" in state:
            self.time = float(state["t"])


def trajectory_states(ref: ReferenceSnake, steps: int, every: int, gamma_fn) -> list:
    """Run ``steps`` steps. Before each one, set ``ref.gamma[:] = gamma_fn(ref.time)``.

    Returns ``ref.get_state()`` taken at step 0 (the initial state) and then
    after every ``every`` steps.
    """
    out = [ref.get_state()]
    for k in range(1, steps + 1):
        ref.gamma[:] = gamma_fn(ref.time)
        ref.step()
        if k % every == 0:
            out.append(ref.get_state())
    return out
