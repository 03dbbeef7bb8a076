"""The state the task's inner loop carries from substep to substep.

It sits below both users: `spikingsoft.task` (the readable torch loop, `control_substep`) and `spikingsoft.fused`
(the same loop in one C++ or CUDA-graph call) build and return it, so neither imports the other.
"""

from __future__ import annotations

from typing import NamedTuple

from torch import Tensor

from .physics import RodState


class LoopState(NamedTuple):
    """What the inner loop carries from substep to substep (batch last)."""

    rod: RodState
    ctrl: tuple[Tensor, ...]
    destroyed: Tensor
    """(B,) bool."""
    reached: Tensor
    """(B,) bool, the head has touched the target."""
    active: Tensor
    """(B,) substeps played in this env step before freezing (for the game time)."""
    silent: Tensor
    """(B,) (substep, segment) pairs with zero torque in this env step."""
    torque: Tensor
    """(m, B) the last substep's torques, N·m."""
    effort: Tensor
    """(B,) sum of |Γ_s| over the (substep, segment) pairs played in this env step, N·m."""
    work: Tensor
    """(B,) the absolute work of the segment torques in this env step, J: the sum over played substeps and
    segments of |Γ_s (ω_first - ω_last)·z| dt (`physics.forcing.segment_power`), with ω the angular velocity at
    the end of the substep (a right Riemann sum of the integral of |Γ·ω| dt)."""
