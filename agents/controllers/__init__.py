"""Controller registry: scenario name -> class. Each class takes (vehicle, scenario) tables."""

from __future__ import annotations

import importlib
from typing import Any

from agents.controller import Controller
from shoal.defaults import DEFAULT_CONTROLLER
from shoal.errors import ScenarioError

# name -> "module:Class"; modules import lazily so a process loads only what it runs.
CONTROLLERS: dict[str, str] = {
    "pf": "agents.controllers.pf:PathFollowing",
    "clf_nominal": "agents.controllers.clf:ClfNominal",
    "clf_adaptive": "agents.controllers.clf:ClfAdaptive",
    "clf_rotating": "agents.controllers.clf:ClfRotating",
    "nominal": "agents.controllers.mpf:NominalMPF",
    "fosm": "agents.controllers.mpf:RmpfFosm",
    "fosm-do": "agents.controllers.mpf:RmpfFosmDo",
    "cpf": "agents.controllers.cpf:CooperativePathFollowing",
    "safety_filter": "agents.controllers.safety_filter:SafetyFilter",
    "clf_cbf": "agents.controllers.clf_cbf:ClfCbfPathFollowing",
}
MPF_CONTROLLERS = ("nominal", "fosm", "fosm-do")  # chapter 3's, compared by `shoal compare`


def make_controller(vehicle: dict[str, Any], scenario: dict[str, Any], key: str) -> Controller:
    """Build vehicle `vehicle`'s controller; `key` names its table in errors."""
    name = vehicle.get("controller", DEFAULT_CONTROLLER)
    if not isinstance(name, str) or name not in CONTROLLERS:
        known = ", ".join(sorted(CONTROLLERS))
        raise ScenarioError(f"{key}.controller", f"unknown controller {name!r} (one of {known})")
    module, cls = CONTROLLERS[name].split(":")
    return getattr(importlib.import_module(module), cls)(vehicle, scenario, key)
