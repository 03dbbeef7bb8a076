"""SpikingSoft: one DTS neuron per segment, closing the loop from segment deformation to segment torque.

Action per segment (μ_s, σ_s) in [-bound, bound] (bound 3.25), laid out (μ_0, σ_0, μ_1, σ_1, ...);
u_p = μ + |σ|, u_n = μ - |σ|. The neuron's input is the segment deformation d (rad), its output the torque
Γ = C_t·o. The observation adds the m membrane potentials.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from ..errors import ConfigError
from .base import Controller, State
from .dts_neuron import dts_step, thresholds


@dataclass(frozen=True)
class DTSController(Controller):
    c_q: float = 5.0
    """Input gain C_q."""
    c_t: float = 0.1
    """Torque per spike C_t, N·m."""
    tau: float = 0.1
    """Membrane time constant τ, s."""
    bound: float = 3.25
    """|μ|, |σ| ≤ bound."""

    name = "dts"
    needs_deformation = True
    spiking = True

    def __post_init__(self) -> None:
        if not self.tau > self.dt:
            raise ConfigError(f"controller.tau={self.tau} is not valid: it must exceed the substep dt={self.dt}.")
        if not self.bound > 0:
            raise ConfigError(f"controller.bound={self.bound} is not valid: the threshold range must be positive.")
        if not self.c_t >= 0:
            raise ConfigError(f"controller.c_t={self.c_t} is not valid: the torque per spike must be >= 0.")
        if not self.c_q > 0:
            raise ConfigError(f"controller.c_q={self.c_q} is not valid: the input gain must be positive (the "
                              "paper's is 5).")

    @property
    def action_dim(self) -> int:
        return 2 * self.segments

    @property
    def action_bounds(self) -> tuple[float, float]:
        return (-self.bound, self.bound)

    @property
    def obs_dim(self) -> int:
        return self.segments

    def init_state(self, batch: int, like: Tensor) -> State:
        z = like.new_zeros(self.segments, batch)
        return (z, z.clone())  # membrane potential u, last output o

    def prepare(self, action: Tensor) -> State:
        mu, sigma = self.per_segment(self.clip(action))
        return thresholds(mu, sigma)  # (u_n, u_p), each (m, B)

    def torques(self, state: State, prep: State, deformation: Tensor | None) -> tuple[Tensor, State]:
        u, o = state
        u_n, u_p = prep
        u, o = dts_step(u, o, deformation, u_n, u_p, self.c_q, self.dt / self.tau)
        return self.c_t * o, (u, o)

    def observation(self, state: State) -> Tensor:
        return state[0].T

    def mirror(self) -> tuple[list[float], list[float]]:
        """Mirrored, the deformation and so the membrane potential change sign, and thresholds (u_n, u_p) become
        (-u_p, -u_n): μ_s -> -μ_s with |σ_s| kept (actions interleaved μ_0, σ_0, μ_1, ...)."""
        return [-1.0, 1.0] * self.segments, [-1.0] * self.segments

    def readouts(self, state: State, prep: State) -> dict[str, Tensor]:
        return {"membrane": state[0].T, "spikes": state[1].T, "u_n": prep[0].T, "u_p": prep[1].T}
