"""Vanilla RL: the action is the segment torque itself, Γ_s in [-torque_limit, torque_limit].

The paper's literal range is [-50, 50]; the default limit is C_t = 0.1, the DTS controller's torque budget
(README, "Where the paper is vague"). At `torque_limit=50` the first policies (a Gaussian of std 1 N·m) destroy
nearly every episode of this soft rod (E = 50), and PPO still learns to act small (results/torque_bound). A bound
other than the default is a method of its own in tables and labels ("torque50").
Nothing is added to the observation.
"""

from __future__ import annotations

from dataclasses import dataclass

from torch import Tensor

from ..errors import ConfigError
from .base import Controller, State


@dataclass(frozen=True)
class TorqueController(Controller):
    torque_limit: float = 0.1
    """N·m."""

    name = "torque"

    @classmethod
    def method_settings(cls, params: dict) -> dict:
        limit = float(params.get("torque_limit", cls.torque_limit))
        return {} if limit == cls.torque_limit else {"torque_limit": limit}

    def __post_init__(self) -> None:
        if not self.torque_limit > 0:
            raise ConfigError(f"controller.torque_limit={self.torque_limit} is not valid: it must be positive.")

    @property
    def action_dim(self) -> int:
        return self.segments

    @property
    def action_bounds(self) -> tuple[float, float]:
        return (-self.torque_limit, self.torque_limit)

    def prepare(self, action: Tensor) -> State:
        return (self.clip(action).T.contiguous(),)

    def torques(self, state: State, prep: State, deformation: Tensor | None) -> tuple[Tensor, State]:
        return prep[0], state

    def observation(self, state: State) -> Tensor:
        raise AssertionError("the torque controller adds nothing to the observation")

    def mirror(self) -> tuple[list[float], list[float]]:
        """Mirrored, every segment torque changes sign."""
        return [-1.0] * self.segments, []
