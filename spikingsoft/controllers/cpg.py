"""Matsuoka CPG baseline (Liu, Onal and Fu, T-RO 2023), one extensor/flexor pair per segment, chain-coupled.

Our reading of the network (the SpikingSoft paper gives only the GA-tuned constants). For segment i, with
membrane potentials x, adaptation (self-inhibition) states y, outputs z = max(0, x), and tonic inputs u from the
agent:

    τ_r ẋ_i^e = -x_i^e - a z_i^f - b y_i^e - Σ_j w_ij z_j^e + u_i^e        τ_a ẏ_i^e = z_i^e - y_i^e
    τ_r ẋ_i^f = -x_i^f - a z_i^e - b y_i^f - Σ_j w_ij z_j^f + u_i^f        τ_a ẏ_i^f = z_i^f - y_i^f

    Γ_i = C_t · A · (z_i^e - z_i^f)

- a = 2.18 (mutual inhibition between the pair), b = 10.05 (self-inhibition through adaptation),
  τ_r = 0.56 s ("discharge rate", the membrane time constant), τ_a = 1.76 s ("adaptation rate"), A = 2.30
  ("amplitude ratio").
- The two coupling weights connect neighbouring segments along the chain, inhibitory like Matsuoka's mutual
  couplings: w_{i,i-1} = 9.13 from the segment ahead (head to tail, which sets the travelling direction of the
  wave) and w_{i,i+1} = 0.73 from the segment behind. Same-type neurons are coupled (extensor to extensor,
  flexor to flexor), as in Liu et al.'s chain.
- Integrated with explicit Euler at the physics substep dt. The extensors start at x0 = 0.1, everything else at
  zero: from a perfectly symmetric start a pair with equal tonic inputs would never oscillate.
The action is the tonic inputs (u_i^e, u_i^f) per segment, laid out (u_0^e, u_0^f, u_1^e, ...), in
[0, tonic_max]. The observation adds nothing (as in the paper). Silence (Γ = 0) happens when both neurons of a
pair are inactive.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from ..errors import ConfigError
from .base import Controller, State


def _shift(z: Tensor, k: int) -> Tensor:
    """z shifted along the segment dim (0): k = +1 gives z_{i-1} (zero at the head), k = -1 gives z_{i+1}."""
    zero = torch.zeros_like(z[:1])
    return torch.cat((zero, z[:-1])) if k == 1 else torch.cat((z[1:], zero))


@dataclass(frozen=True)
class CPGController(Controller):
    amplitude: float = 2.30
    self_inhibition: float = 10.05
    mutual_inhibition: float = 2.18
    tau_r: float = 0.56
    tau_a: float = 1.76
    w_ahead: float = 9.13
    """Coupling from segment i-1 (nearer the head)."""
    w_behind: float = 0.73
    """Coupling from segment i+1."""
    c_t: float = 0.1
    tonic_max: float = 1.5
    """Upper bound of the tonic inputs; at 1.5 the torque peaks near C_t, the DTS controller's budget."""
    x0: float = 0.1
    """Initial extensor potential: breaks the pair's symmetry so equal tonic inputs still oscillate."""

    name = "cpg"

    def __post_init__(self) -> None:
        for k in ("tau_r", "tau_a", "tonic_max"):
            if not getattr(self, k) > 0:
                raise ConfigError(f"controller.{k}={getattr(self, k)} is not valid: it must be positive.")

    @property
    def action_dim(self) -> int:
        return 2 * self.segments

    @property
    def action_bounds(self) -> tuple[float, float]:
        return (0.0, self.tonic_max)

    def init_state(self, batch: int, like: Tensor) -> State:
        z = like.new_zeros(self.segments, batch)
        return (z + self.x0, z.clone(), z.clone(), z.clone())  # x_e, x_f, y_e, y_f

    def prepare(self, action: Tensor) -> State:
        u_e, u_f = self.per_segment(self.clip(action))
        return (u_e, u_f)

    def torques(self, state: State, prep: State, deformation: Tensor | None) -> tuple[Tensor, State]:
        x_e, x_f, y_e, y_f = state
        u_e, u_f = prep
        z_e, z_f = x_e.clamp(min=0.0), x_f.clamp(min=0.0)
        chain_e = self.w_ahead * _shift(z_e, 1) + self.w_behind * _shift(z_e, -1)
        chain_f = self.w_ahead * _shift(z_f, 1) + self.w_behind * _shift(z_f, -1)
        a, b, h = self.mutual_inhibition, self.self_inhibition, self.dt
        dx_e = (-x_e - a * z_f - b * y_e - chain_e + u_e) / self.tau_r
        dx_f = (-x_f - a * z_e - b * y_f - chain_f + u_f) / self.tau_r
        dy_e = (z_e - y_e) / self.tau_a
        dy_f = (z_f - y_f) / self.tau_a
        gamma = self.c_t * self.amplitude * (z_e - z_f)
        return gamma, (x_e + h * dx_e, x_f + h * dx_f, y_e + h * dy_e, y_f + h * dy_f)

    def observation(self, state: State) -> Tensor:
        raise AssertionError("the CPG controller adds nothing to the observation")

    def readouts(self, state: State, prep: State) -> dict[str, Tensor]:
        return {"cpg_extensor": state[0].T, "cpg_flexor": state[1].T}
