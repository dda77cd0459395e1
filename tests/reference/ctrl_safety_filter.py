"""Vessel safety filter (thesis sec. 4.1): PF law (2.28) + (4.1) on the planner's B-spline,
filtered by the obstacle CBF QP (4.5).

Obstacles arrive as bounding-box corners (obs.obstacles); each is fitted with an ellipse of
fixed axis ratio (remark, Fig. 4.2) and grown so that keeping the controlled point p_eps out of
it keeps the whole body ellipse out of the obstacle's ellipse (`inflate` by the body's reach
from p_eps: a + |eps_x - body_offset|). On every new obstacle id, and on reaching a goal, the
planner draws a new B-spline from p_eps to the current goal and gamma is reset to 0.
After the last goal the vessel stops. Config keys: docs/safety.md.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.controller import ControlOutput, Observation, QPReport
from agents.params import controller_params, param
from shoal.control.planner import inflate, plan_path
from shoal.control.sampled_margin import obstacle_l2, sampled_margin
from shoal.errors import ScenarioError
from shoal.geometry.body import vehicle_body
from shoal.geometry.paths import BSplinePath

from .cbf import obstacle_rows, safety_filter
from .ellipse import Ellipse, fit_to_box
from .pf import offset_point, path_variable_rate, pf_error, pf_law


def read_goals(vehicle: dict[str, Any], key: str) -> list[np.ndarray]:
    goals = vehicle.get("goals")
    if not isinstance(goals, list) or not goals:
        raise ScenarioError(f"{key}.goals", "required: a list of [x, y] goal waypoints")
    out = []
    for i, g in enumerate(goals):
        if not isinstance(g, list) or len(g) != 2 or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in g):
            raise ScenarioError(f"{key}.goals[{i}]", f"expected [x, y], got {g!r}")
        out.append(np.asarray(g, float))
    return out


class SafetyFilter:
    def __init__(self, vehicle: dict[str, Any], scenario: dict[str, Any], key: str) -> None:
        p = controller_params(vehicle, scenario)
        pk = f"{key}.params"
        world, safety = scenario["world"], scenario.get("safety", {})
        self.kp = np.diag(param(p, "kp", [0.5, 0.5], pk))
        self.eps = param(p, "eps", [1.0, 0.0], pk)
        self.v_d = param(p, "v_d", 1.0, pk)
        self.k_e = param(p, "k_e", 0.5, pk)
        self.beta = param(p, "beta", 1.0, pk)
        self.margin = param(p, "margin", 2.0, pk)
        self.goal_radius = param(p, "goal_radius", 2.0, pk)
        self.use_planner = param(p, "planner", True, pk)
        self.ratio = param(p, "axis_ratio", float(safety.get("obstacle_axis_ratio", 0.6)), pk)
        v_max = param(p, "v_max", float(world["v_max"]), pk)
        v_min = param(p, "v_min", float(world["v_min"]), pk)
        w_max = param(p, "omega_max", float(world["omega_max"]), pk)
        self.u_min, self.u_max = np.array([v_min, -w_max]), np.array([v_max, w_max])
        if self.eps[0] == 0:
            raise ScenarioError(f"{pk}.eps", "eps_x must be non-zero (Delta_eps singular, 2.25)")
        if self.eps[1] != 0:
            raise ScenarioError(f"{pk}.eps", "sec. 4.1 uses eps_y = 0")
        if not 0 < self.ratio <= 1:
            raise ScenarioError(f"{pk}.axis_ratio", "must be in (0, 1]")
        # the sampled-data margin of each obstacle, m = T L2 / (2 beta) (sampled_margin.py),
        # instead of the former constant h_margin = 0.01 (tests/reference/__init__.py)
        self.period = 1.0 / float(scenario["run"]["control_rate"])
        self.v_abs, self.omega_abs = float(max(abs(v_min), abs(v_max))), float(w_max)
        for name in ("beta", "goal_radius"):
            if not getattr(self, name) > 0:
                raise ScenarioError(f"{pk}.{name}", "must be positive")
        body = vehicle_body(vehicle, scenario, key)
        self.reach = float(body.axes[0] + abs(self.eps[0] - body.offset))
        self.goals = read_goals(vehicle, key)
        self.goal_index = 0
        self.obstacles: dict[int, Ellipse] = {}
        start = np.asarray(vehicle["start"], float)
        self.path = self._plan(offset_point(start, self.eps))
        self.gamma = 0.0
        self.replans = 0

    def _plan(self, p_from: np.ndarray) -> BSplinePath:
        goal = self.goals[self.goal_index]
        if np.hypot(*(goal - p_from)) < 1e-3:
            p_from = p_from - 1e-2 * np.array([1.0, 0.0])
        obstacles = list(self.obstacles.values()) if self.use_planner else []
        return plan_path(p_from, goal, obstacles, self.margin).path

    def _fit(self, corners: np.ndarray) -> Ellipse:
        return inflate(fit_to_box(corners, self.ratio), self.reach)

    def _margin(self, e: Ellipse) -> float:
        return sampled_margin(self.period, self.beta, obstacle_l2(
            self.period, self.v_abs, self.omega_abs, float(self.eps[0]), float(min(e.axes))))

    def step(self, obs: Observation) -> ControlOutput:
        pose = np.asarray(obs.pose, float)
        p_eps = offset_point(pose, self.eps)
        new_ids = set(obs.obstacles) - set(self.obstacles)
        for oid, corners in obs.obstacles.items():
            self.obstacles[oid] = self._fit(corners)
        done = self.goal_index >= len(self.goals)
        if not done and np.hypot(*(p_eps - self.goals[self.goal_index])) <= self.goal_radius:
            self.goal_index += 1
            done = self.goal_index >= len(self.goals)
            if not done:
                self.path, self.gamma = self._plan(p_eps), 0.0
                self.replans += 1
        elif not done and new_ids and self.use_planner:
            self.path, self.gamma = self._plan(p_eps), 0.0  # gamma reset (sec. 4.1.3)
            self.replans += 1
        p_d, grad = self.path.point(self.gamma), self.path.tangent(self.gamma)
        e = pf_error(pose, self.eps, p_d)
        if done:
            gamma_dot, u_nom = 0.0, np.zeros(2)
        else:
            gamma_dot = path_variable_rate(e, pose[2], grad, self.v_d, self.k_e)  # (4.1)
            u_nom = pf_law(e, pose[2], grad, gamma_dot, self.kp, self.eps)  # (2.28)
        rows = [row for oid, e in self.obstacles.items()  # (4.3)-(4.5)
                for row in obstacle_rows(pose, self.eps, {oid: e}, self.beta,
                                         self._margin(e))]
        out = safety_filter(u_nom, rows, self.u_min, self.u_max)
        values = {"path_error": float(np.hypot(*e)), "goals_reached": float(self.goal_index),
                  "replans": float(self.replans)}
        if rows:
            values["barrier_min_obstacle"] = min(r.h for r in rows)
        qp = QPReport(status=out.status, solve_us=out.solve_us,
                      active=[rows[k].id for k in out.active],
                      fallback=out.status == "fallback")
        result = ControlOutput(u=out.u, gamma=self.gamma, gamma_dot=gamma_dot, values=values,
                               qp=qp)
        self.gamma += gamma_dot * obs.dt
        return result
