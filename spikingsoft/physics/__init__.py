"""Batched Cosserat-rod soft snake in torch, reproducing PyElastica 1.0.0. Knows nothing of RL."""

from .rod import RodParams, RodState, straight_rod
from .snake import Snake, SnakeConfig
from .stepper import SimParams, guarded_substep, is_destroyed, substep

__all__ = [
    "RodParams", "RodState", "SimParams", "Snake", "SnakeConfig", "guarded_substep", "is_destroyed", "straight_rod",
    "substep",
]
