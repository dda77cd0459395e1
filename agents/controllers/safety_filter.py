"""Vessel safety filter (thesis sec. 4.1): PF law (2.28) + (4.1) on the planner's B-spline,
filtered by the obstacle CBF QP (4.5), its rows robust to the sea (shoal/control/robust_cbf.py).

Obstacles arrive as bounding-box corners (obs.obstacles); each is fitted with an ellipse of
fixed axis ratio (remark, Fig. 4.2) and grown so that keeping the controlled point p_eps out of
it keeps the whole body ellipse out of the obstacle's ellipse (`inflate` by the body's reach
from p_eps: a + |eps_x - body_offset|), and by the autopilot lag's reach tau V: the rows keep
the look-ahead point q = p_eps + tau R Delta_eps nu out, which is within tau V of p_eps. Each
obstacle's row uses the sampled-data margin m = T L2 / (2 beta) of its grown ellipse
(`robust_obstacle_l2`), computed when the obstacle is fitted. On every new obstacle id, and on
reaching a goal, the planner draws a new B-spline from p_eps to the current goal (around the
grown ellipses) and gamma is reset to 0. After the last goal the vessel stops. A restarted
vessel resumes its route: the goal of the route segment (start -> goal_0 -> ...) nearest to
it (`route_goal_index`), planned from where it is.
Config keys: docs/safety.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from agents.controller import ControlOutput, Observation, QPReport
from agents.params import from_scenario, non_negative, positive, read_params, spec_field
from shoal.control.cbf import BarrierRow, safety_filter
from shoal.control.pf import offset_point, path_variable_rate, pf_error, pf_law
from shoal.control.planner import inflate, plan_path
from shoal.control.resync import route_goal_index
from shoal.control.robust_cbf import SeaBounds, lag_reach, robust_obstacle_l2, robust_obstacle_row
from shoal.control.sampled_margin import sampled_margin
from shoal.errors import ScenarioError
from shoal.geometry.body import vehicle_body
from shoal.geometry.ellipse import Ellipse, fit_to_box
from shoal.geometry.paths import BSplinePath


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




@dataclass(frozen=True)
class SafetyFilterParams:
    """Parameters of "safety_filter" (docs/safety.md, docs/scenarios.md)."""

    kp: np.ndarray = spec_field([0.5, 0.5])  # diag K_p of the PF law (2.28)
    eps: np.ndarray = spec_field([1.0, 0.0])  # offset point (2.23); sec. 4.1 has eps_y = 0
    v_d: float = spec_field(1.0)  # m/s along the planned path (4.1)
    k_e: float = spec_field(0.5)  # (4.2)
    beta: float = positive(1.0)  # class-K gain of the CBF rows (4.5)
    margin: float = spec_field(2.0)  # m, planner clearance around obstacles
    goal_radius: float = positive(2.0)  # m, a goal counts as reached within it
    planner: bool = spec_field(True)  # B-spline re-planning around detections (sec. 4.1.3)
    axis_ratio: float = from_scenario("safety.obstacle_axis_ratio")  # b/a of fitted ellipses
    v_max: float = from_scenario("world.v_max")
    v_min: float = from_scenario("world.v_min")
    omega_max: float = from_scenario("world.omega_max")
    # what the rows are robust to (docs/safety.md "Robust to the sea"), in SeaBounds order
    d_v_bound: float = non_negative(0.0)
    d_omega_bound: float = non_negative(0.0)
    position_error: float = non_negative(0.0)
    heading_error: float = non_negative(0.0)
    autopilot_tau: float = non_negative(0.0)


SEA_KEYS = ("d_v_bound", "d_omega_bound", "position_error", "heading_error", "autopilot_tau")


class SafetyFilter:
    coordinated = False  # traits read by the vehicle loop (agents/controller.py)
    resync = True
    # whose PathInfo this controller uses: nobody's (the vehicle process subscribes to none)
    path_sources: frozenset[int] | None = frozenset()

    def __init__(self, vehicle: dict[str, Any], scenario: dict[str, Any], key: str) -> None:
        pk = f"{key}.params"
        p = read_params(SafetyFilterParams, vehicle, scenario, key)
        self.kp, self.eps, self.v_d, self.k_e = np.diag(p.kp), p.eps, p.v_d, p.k_e
        self.beta, self.margin, self.goal_radius = p.beta, p.margin, p.goal_radius
        self.use_planner, self.ratio = p.planner, p.axis_ratio
        v_max, v_min, w_max = p.v_max, p.v_min, p.omega_max
        self.u_min, self.u_max = np.array([v_min, -w_max]), np.array([v_max, w_max])
        if self.eps[0] == 0:
            raise ScenarioError(f"{pk}.eps", "eps_x must be non-zero (Delta_eps singular, 2.25)")
        if self.eps[1] != 0:
            raise ScenarioError(f"{pk}.eps", "sec. 4.1 uses eps_y = 0")
        if not 0 < self.ratio <= 1:
            raise ScenarioError(f"{pk}.axis_ratio", "must be in (0, 1]")
        self.sea = SeaBounds(*(getattr(p, name) for name in SEA_KEYS))
        self.period = 1.0 / float(scenario["run"]["control_rate"])
        self.v_abs = float(max(abs(v_min), abs(v_max)))
        self.omega_abs = float(w_max)
        if not v_min <= 0 <= v_max:
            raise ScenarioError(f"{pk}.v_min", "the input box must hold v = 0 (the autopilot's "
                                "velocity state starts at rest and stays in the box)")
        try:
            sampled_margin(self.period, self.beta, 0.0)
        except ValueError as exc:
            raise ScenarioError(f"{pk}.beta", str(exc)) from None
        body = vehicle_body(vehicle, scenario, key)
        self.reach = float(body.axes[0] + abs(self.eps[0] - body.offset))
        self.lag_reach = lag_reach(self.sea.tau, self.v_abs, self.omega_abs, float(self.eps[0]))
        self.goals = read_goals(vehicle, key)
        self.goal_index = 0
        self.obstacles: dict[int, Ellipse] = {}
        self.margins: dict[int, float] = {}  # per obstacle: m = T L2 / (2 beta)
        start = np.asarray(vehicle["start"], float)
        self.route = np.vstack([offset_point(start, self.eps), *self.goals])  # from p_eps
        self.path = self._plan(self.route[0])
        self.gamma = 0.0
        self.replans = 0

    def _plan(self, p_from: np.ndarray) -> BSplinePath:
        goal = self.goals[self.goal_index]
        if np.hypot(*(goal - p_from)) < 1e-3:
            p_from = p_from - 1e-2 * np.array([1.0, 0.0])
        obstacles = list(self.obstacles.values()) if self.use_planner else []
        return plan_path(p_from, goal, obstacles, self.margin).path

    def _fit(self, corners: np.ndarray) -> tuple[Ellipse, float]:
        """The grown ellipse of a box and its sampled-data margin (docs/safety.md)."""
        e = inflate(fit_to_box(corners, self.ratio), self.reach + self.lag_reach)
        l2 = robust_obstacle_l2(self.period, self.v_abs, float(self.u_max[0] - self.u_min[0]),
                                self.omega_abs, float(self.eps[0]), float(min(e.axes)), self.sea)
        return e, sampled_margin(self.period, self.beta, l2)

    def resync_gamma(self, obs: Observation, consensus: float | None) -> float | None:
        """A restarted vessel (`OwnResync`): fit the obstacles known now, head for the goal of
        the nearest route segment and plan to it from p_eps; gamma 0 on that path."""
        p_eps = offset_point(np.asarray(obs.pose, float), self.eps)
        for oid, corners in obs.obstacles.items():
            self.obstacles[oid], self.margins[oid] = self._fit(corners)
        self.goal_index = route_goal_index(self.route, p_eps)
        self.path = self._plan(p_eps)
        return 0.0

    def _rows(self, pose: np.ndarray, vel: np.ndarray) -> list[BarrierRow]:
        """(4.3)-(4.5) at the look-ahead point, tightened (robust_cbf.robust_obstacle_row)."""
        rows = []
        for oid, e in self.obstacles.items():
            a, b, h = robust_obstacle_row(pose, vel, float(self.eps[0]), e.center, e.H,
                                          self.beta, self.margins[oid], self.sea, self.v_abs,
                                          self.omega_abs)
            rows.append(BarrierRow(a, b, h, oid, "obstacle"))
        return rows

    def step(self, obs: Observation) -> ControlOutput:
        pose = np.asarray(obs.pose, float)
        p_eps = offset_point(pose, self.eps)
        new_ids = set(obs.obstacles) - set(self.obstacles)
        for oid, corners in obs.obstacles.items():
            self.obstacles[oid], self.margins[oid] = self._fit(corners)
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
        rows = self._rows(pose, np.asarray(obs.vel, float))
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
