"""PF controller: law (2.28) with the path variable law (4.1)-(4.2), on a fixed path."""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.controller import ControlOutput, Observation
from agents.params import controller_params, param
from shoal.errors import ScenarioError
from shoal.geometry.paths import path_from_table

from .pf import path_variable_rate, pf_error, pf_law


class PathFollowing:
    def __init__(self, vehicle: dict[str, Any], scenario: dict[str, Any], key: str) -> None:
        p = controller_params(vehicle, scenario)
        pk = f"{key}.params"
        self.kp = np.diag(param(p, "kp", [0.5, 0.5], pk))
        self.eps = param(p, "eps", [1.0, 0.0], pk)
        self.v_d = param(p, "v_d", 1.0, pk)
        self.k_e = param(p, "k_e", 0.5, pk)
        self.v_max = param(p, "v_max", float(scenario["world"]["v_max"]), pk)
        self.omega_max = param(p, "omega_max", float(scenario["world"]["omega_max"]), pk)
        if self.eps[0] == 0:
            raise ScenarioError(f"{pk}.eps", "eps_x must be non-zero (Delta_eps singular, 2.25)")
        self.path = path_from_table(vehicle["path"], f"{key}.path")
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

