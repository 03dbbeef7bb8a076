"""What every controller provides to the environment.

A controller turns the agent's action, held for one env step (500 substeps at 2 Hz), and the rod state into
segment torques at every substep. It knows nothing of PPO. Its internal state is a tuple of (m, B) tensors
(batch last, like the rod's).

    prep   = controller.prepare(action)                 # once per env step, action (B, action_dim)
    for each substep:
        gamma, cstate = controller.torques(cstate, prep, d)   # d: segment deformation (m, B), rad
    extra  = controller.observation(cstate)             # (B, obs_dim) appended to the observation
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

State = tuple[Tensor, ...]


@dataclass(frozen=True)
class Controller:
    """Base: subclasses set the bounds and implement the four methods."""

    segments: int
    """m."""
    dt: float
    """Substep, s."""

    name = "base"
    needs_deformation = False
    """Whether `torques` reads the segment deformation (the env skips computing it otherwise)."""
    spiking = False
    """Whether each non-zero torque is a neuron's spike (evaluation then counts spikes per episode)."""

    @property
    def action_dim(self) -> int:
        raise NotImplementedError

    @property
    def action_bounds(self) -> tuple[float, float]:
        """(low, high), the same for every action component."""
        raise NotImplementedError

    @property
    def obs_dim(self) -> int:
        return 0

    def init_state(self, batch: int, like: Tensor) -> State:
        return ()

    def prepare(self, action: Tensor) -> State:
        """Per-env-step constants from the action (B, action_dim), clipped to the bounds."""
        raise NotImplementedError

    def torques(self, state: State, prep: State, deformation: Tensor | None) -> tuple[Tensor, State]:
        """One substep: segment torques (m, B) in N·m and the new controller state."""
        raise NotImplementedError

    def observation(self, state: State) -> Tensor:
        """(B, obs_dim) appended to the environment's observation."""
        raise NotImplementedError

    def readouts(self, state: State, prep: State) -> dict[str, Tensor]:
        """Extra per-env (B, ·) tensors for evaluation and recording (membrane potentials, thresholds, ...)."""
        return {}

    @classmethod
    def method_settings(cls, params: dict) -> dict:
        """Of a controller configuration (the `controller` config group, a dict), the settings that make it a method
        of its own beside this controller's default one (they name it in tables and labels); none by default."""
        return {}

    def mirror(self) -> tuple[list[float], list[float]] | None:
        """The controller's part of the task's mirror symmetry (reflection y -> -y of the plane, under which every
        torque about z and every segment deformation changes sign): (action signs (action_dim,), extra-observation
        signs (obs_dim,)) such that playing the action a·signs from the mirrored state gives the mirrored motion;
        None if the controller is not mirror-symmetric."""
        return None

    def clip(self, action: Tensor) -> Tensor:
        lo, hi = self.action_bounds
        return action.clamp(lo, hi)

    def per_segment(self, action: Tensor) -> Tensor:
        """(B, m·k) action -> (k, m, B): component, segment, env."""
        return action.reshape(action.shape[0], self.segments, -1).permute(2, 1, 0)
