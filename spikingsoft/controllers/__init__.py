"""Controllers: each turns the agent's action and the rod's state into segment torques at every substep."""

from __future__ import annotations

from ..errors import ConfigError
from ..settings import from_dict
from .base import Controller
from .cpg import CPGController
from .dts import DTSController
from .torque import TorqueController

CONTROLLERS: dict[str, type[Controller]] = {"dts": DTSController, "torque": TorqueController, "cpg": CPGController}


def make_controller(name: str, segments: int, dt: float, **params) -> Controller:
    """Build a controller by name; unknown names and settings are refused in one sentence."""
    if name not in CONTROLLERS:
        raise ConfigError(f"unknown controller {name!r}; accepted: {', '.join(CONTROLLERS)}.")
    return from_dict(CONTROLLERS[name], params, f"controller={name}", prefix="controller", segments=segments, dt=dt)


__all__ = ["CONTROLLERS", "CPGController", "Controller", "DTSController", "TorqueController", "make_controller"]
