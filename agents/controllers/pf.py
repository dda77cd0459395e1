"""PF controller: law (2.28) with the path variable law (4.1)-(4.2), on a fixed path."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from agents.controller import ControlOutput, Observation
from agents.params import from_scenario, read_params, spec_field
from shoal.control.pf import path_variable_rate, pf_error, pf_law
from shoal.errors import ScenarioError
from shoal.geometry.paths import path_from_table


@dataclass(frozen=True)
class PfParams:
    """Parameters of "pf" (docs/scenarios.md)."""

    kp: np.ndarray = spec_field([0.5, 0.5])  # diag K_p of (2.28)
    eps: np.ndarray = spec_field([1.0, 0.0])  # offset point (2.23), m
    v_d: float = spec_field(1.0)  # m/s along the path (4.1)
    k_e: float = spec_field(0.5)  # (4.2)
    v_max: float = from_scenario("world.v_max")
    omega_max: float = from_scenario("world.omega_max")


class PathFollowing:
    coordinated = False  # traits read by the vehicle loop (agents/controller.py)
    resync = True
    # whose PathInfo this controller uses: nobody's (the vehicle process subscribes to none)
    path_sources: frozenset[int] | None = frozenset()

    def __init__(self, vehicle: dict[str, Any], scenario: dict[str, Any], key: str) -> None:
        pk = f"{key}.params"
        p = read_params(PfParams, vehicle, scenario, key)
        self.kp, self.eps = np.diag(p.kp), p.eps
        self.v_d, self.k_e, self.v_max, self.omega_max = p.v_d, p.k_e, p.v_max, p.omega_max
        if self.eps[0] == 0:
            raise ScenarioError(f"{pk}.eps", "eps_x must be non-zero (Delta_eps singular, 2.25)")
        self.path = path_from_table(vehicle.get("path", {}), f"{key}.path")
        self.gamma = float(vehicle.get("gamma0", 0.0))

    def step(self, obs: Observation) -> ControlOutput:
        pose = obs.pose
        p_d = self.path.point(self.gamma)
        grad = self.path.tangent(self.gamma)
        e = pf_error(pose, self.eps, p_d)
        gamma_dot = path_variable_rate(e, pose[2], grad, self.v_d, self.k_e)
        if not self.path.closed and self.gamma >= self.path.length:
            gamma_dot = max(gamma_dot, 0.0)
        u = pf_law(e, pose[2], grad, gamma_dot, self.kp, self.eps)
        u = np.clip(u, [-self.v_max, -self.omega_max], [self.v_max, self.omega_max])
        out = ControlOutput(u=u, gamma=self.gamma, gamma_dot=gamma_dot,
                            values={"path_error": float(np.hypot(*e)), "e_x": float(e[0]),
                                    "e_y": float(e[1])})
        self.gamma += gamma_dot * obs.dt
        return out

