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


def method_settings(controller_cfg: dict) -> dict:
    """The settings that make a controller configuration a method of its own in tables, labels and figures (e.g.
    {"torque_limit": 50.0} for vanilla torque at a bound other than its default); {} for the default method."""
    cls = CONTROLLERS.get(controller_cfg.get("name"))
    return cls.method_settings(controller_cfg) if cls else {}


def settings_text(settings: dict) -> str:
    """A method's settings as table and index rows show them after its name: " (torque_limit=50)"; "" for none."""
    return " (" + ", ".join(f"{k}={v:g}" for k, v in settings.items()) + ")" if settings else ""


def method_name(controller_cfg: dict) -> str:
    """The short name of a controller configuration in run labels, file names and figure legends: the controller's
    name, followed by the value of each setting of `method_settings` ("dts", "torque", "torque50", "torque0.5")."""
    return str(controller_cfg.get("name")) + "".join(f"{v:g}" for v in method_settings(controller_cfg).values())


__all__ = ["CONTROLLERS", "CPGController", "Controller", "DTSController", "TorqueController", "make_controller",
           "method_name", "method_settings", "settings_text"]
