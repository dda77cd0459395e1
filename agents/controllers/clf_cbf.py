"""CLF-CBF safe path following of a B-spline path (thesis sec. 4.2, QP 4.23).

Vehicle i follows its `path` (kind = "bspline") with the CLF (4.6)-(4.7) relaxed by mu, and
keeps its body ellipse clear of every neighbour's ellipse (4.11)-(4.18) and of every lane limit
of the scenario's [[lanes]] (4.19)-(4.22). Neighbour poses and commands (Assumption 5) come from
obs.neighbours; each pose is dead-reckoned with its last command from the time it was sent to
now. The barriers use the body axes grown by `margin` (m) so that the sampled-data loop keeps the
true ellipses apart.
Stale information (docs/faults.md): a neighbour whose last PathInfo is older than `stale_after`
(default: its on-time age, the PathInfo period or one control period, whichever is longer) is
avoided at its last known pose grown by its reachable set (`reachable_ellipse`: moved at most
s_j age, s_j the largest |v| of its own input box plus the current, turned at most
omega_max_j age, up to the next step), with a full, unshared decay (`stale_vehicle_rows`);
if that QP has no solution, the vehicle stops.
Sampled data (docs/safety.md "Sampled-data margins"): the lane rows carry the margin derived at
start-up for this scenario (`margins_for_scenario`) scaled by the command gauge rho(u) (cbf.py),
so stopping keeps every lane row; the vehicle rows keep the tuned `h_margin`. Fallback
(cbf.py): a QP without the CLF that keeps every lane row and relaxes the vehicle rows, else
stop; `fallback_mode` says which (1, 2).
A neighbour never heard is last known at its scenario start at t = 0; a vehicle that has not
heard every neighbour yet after t = 0 (a restarted agent) holds still.
Path variable: gamma_dot = v_d - k_e tanh(-e' grad p_d) (the (4.1) form of the unstated g(e));
k_e defaults to v_d, so the path point waits for a vehicle its barriers hold back. Past the end
of its path the vehicle drives on straight (exit).
Config keys: docs/safety.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from agents.controller import ControlOutput, Neighbour, Observation, QPReport
from agents.params import (
    controller_params,
    from_scenario,
    non_negative,
    optional,
    positive,
    read_params,
    same_as,
    spec_field,
)
from shoal.control.cbf import clf_cbf_qp, clf_row, lane_rows, stale_vehicle_rows, vehicle_rows
from shoal.control.pf import offset_point
from shoal.control.sampled_margin import margins_for_scenario
from shoal.control.stale import reachable_ellipse
from shoal.defaults import setting
from shoal.errors import ScenarioError
from shoal.geometry.body import vehicle_body
from shoal.geometry.lanes import lanes_from_scenario
from shoal.geometry.paths import BSplinePath, path_from_table

FALLBACK_MODES = {"": 0.0, "hard_rows": 1.0, "stop": 2.0}  # values["fallback_mode"]


def dead_reckon(nb: Neighbour, t: float) -> np.ndarray:
    """Neighbour pose advanced from nb.t to t with its last command (exact unicycle arc)."""
    tau = max(0.0, t - nb.t)
    x, y, phi = nb.pose
    v, w = nb.u[0], nb.u[1]
    if abs(w) < 1e-9:
        return np.array([x + v * tau * np.cos(phi), y + v * tau * np.sin(phi), phi])
    phi2 = phi + w * tau
    return np.array([x + v / w * (np.sin(phi2) - np.sin(phi)),
                     y - v / w * (np.cos(phi2) - np.cos(phi)), phi2])


@dataclass(frozen=True)
class ClfCbfParams:
    """Parameters of "clf_cbf" (docs/safety.md, docs/scenarios.md); [ref]: the reference
    implementation's value."""

    eps: np.ndarray = spec_field([1.5, 0.0])  # offset point, m ([ref] eps_x = 1.5 m)
    v_d: float = spec_field(6.0)  # m/s along the path ([ref] 6 and 8)
    # default k_e = v_d: gamma_dot = v_d (1 - tanh(-e . grad p_d)) in [0, 2 v_d], the path
    # point waits for a vehicle its barriers hold back (docs/safety.md, clf_cbf)
    k_e: float = same_as("v_d")
    alpha: float = positive(2.0)  # CLF rate (4.7)
    beta_vehicle: float = positive(1.0)  # (4.18), [ref] 1
    beta_lane: float = positive(5.0)  # (4.22), [ref] 5
    q: float = positive(1.0)  # CLF relaxation weight (4.23)
    margin: float = non_negative(0.1)  # m added to the body axes
    h_margin: float = non_negative(0.01)  # vehicle rows (docs/safety.md)
    v_max: float = from_scenario("world.v_max")
    v_min: float = from_scenario("world.v_min")
    omega_max: float = from_scenario("world.omega_max")
    stale_after: float | None = optional("positive")  # s; default: one PathInfo period


class ClfCbfPathFollowing:
    coordinated = False  # traits read by the vehicle loop (agents/controller.py)
    resync = True

    def __init__(self, vehicle: dict[str, Any], scenario: dict[str, Any], key: str) -> None:
        pk = f"{key}.params"
        world = scenario["world"]
        p = read_params(ClfCbfParams, vehicle, scenario, key)
        self.eps, self.v_d, self.k_e, self.alpha = p.eps, p.v_d, p.k_e, p.alpha
        self.beta_vehicle, self.beta_lane, self.q = p.beta_vehicle, p.beta_lane, p.q
        self.margin, self.h_margin = p.margin, p.h_margin
        v_max, v_min, w_max = p.v_max, p.v_min, p.omega_max
        self.u_min, self.u_max = np.array([v_min, -w_max]), np.array([v_max, w_max])
        if self.eps[0] == 0 or self.eps[1] != 0:
            raise ScenarioError(f"{pk}.eps", "sec. 4.2 needs eps = [eps_x != 0, 0]")
        if not v_min <= 0 <= v_max:
            raise ScenarioError(f"{pk}.v_min", "the input box must contain v_f = 0")
        dt = 1.0 / float(scenario["run"]["control_rate"])
        path_rate = float(setting(scenario, "network.path_rate"))
        # a neighbour is stale once its next PathInfo is overdue (docs/safety.md)
        self.stale_after = p.stale_after if p.stale_after is not None \
            else max(1.0 / path_rate, dt) + 1e-6
        current = float(np.hypot(*setting(scenario, "world.current")))
        self.bodies, self.speed_limits, self.starts = {}, {}, {}
        for i, v in enumerate(scenario["vehicles"]):
            body = vehicle_body(v, scenario, f"vehicles[{i}]")
            if body.offset != 0:
                raise ScenarioError(f"vehicles[{i}].params.body_offset",
                                    "clf_cbf centres the body ellipse at the pose (sec. 4.2): 0")
            self.bodies[v["id"]] = body.axes + self.margin
            pj = controller_params(v, scenario)
            self.speed_limits[v["id"]] = (current + max(
                abs(float(pj.get("v_min", world["v_min"]))),
                abs(float(pj.get("v_max", world["v_max"])))),
                abs(float(pj.get("omega_max", world["omega_max"]))))
            self.starts[v["id"]] = Neighbour(v["id"], 0.0, 0.0, 0.0, 0.0,
                                             np.asarray(v["start"], float), np.zeros(2))
        self.id = vehicle["id"]
        self.axes = self.bodies[self.id]
        table = vehicle.get("path", {})
        if table.get("kind") != "bspline":
            raise ScenarioError(f"{key}.path.kind", "clf_cbf follows a B-spline path (bspline)")
        self.path: BSplinePath = path_from_table(table, f"{key}.path")  # type: ignore[assignment]
        self.lanes = lanes_from_scenario(scenario)
        self.gamma = float(vehicle.get("gamma0", 0.0))
        # derived lane margin of the input box (docs/safety.md "Sampled-data margins"),
        # scaled in the rows by the command gauge rho(u) (cbf.py)
        try:
            self.margins = margins_for_scenario(scenario)
        except ValueError as exc:  # outside the derivation's assumptions: no sound margin
            raise ScenarioError(key, f"clf_cbf has no sampled-data lane margin here: {exc}") \
                from None
        self.lane_margin = self.margins.lane or 0.0

    def step(self, obs: Observation) -> ControlOutput:
        pose = np.asarray(obs.pose, float)
        p_d, grad = self.path.point(self.gamma), self.path.tangent(self.gamma)
        e = offset_point(pose, self.eps) - p_d  # inertial PF error (sec. 4.2)
        gamma_dot = self.v_d - self.k_e * np.tanh(-float(e @ grad))  # gamma_d + g(e)
        known = {**self.starts, **obs.neighbours}
        known.pop(self.id, None)
        unheard = sum(j not in obs.neighbours for j in known)
        if obs.t > 0 and unheard:  # restarted: a neighbour's position is not known yet
            return self._hold(e, unheard)
        fresh, stale = {}, {}
        for j, nb in known.items():
            axes_j = self.bodies.get(j, self.axes)
            age = obs.t - nb.t
            if age <= self.stale_after:
                fresh[j] = (dead_reckon(nb, obs.t), axes_j)
                continue
            v_j, w_j = self.speed_limits.get(j, (float(self.u_max[0]), float(self.u_max[1])))
            stale[j] = (nb.pose, reachable_ellipse(axes_j, age, v_j, w_j, horizon=obs.dt))
        vrows = vehicle_rows(self.id, pose, self.axes, fresh, self.beta_vehicle,
                             self.h_margin)  # (4.17)-(4.18), shared
        vrows += stale_vehicle_rows(pose, self.axes, stale, self.beta_vehicle, self.h_margin)
        lrows = lane_rows(pose, self.axes, self.lanes, self.beta_lane, 0.0,
                          self.lane_margin)  # (4.21)-(4.22), derived margin x rho(u)
        out = clf_cbf_qp(clf_row(e, pose, self.eps, grad, gamma_dot, self.alpha),  # (4.23)
                         vrows + lrows, self.q, self.u_min, self.u_max)
        if out.status == "fallback" and stale:
            # a stale neighbour's reach cannot be kept clear: stop, which keeps every shared
            # row (u = 0 satisfies them while h >= h_margin) and every lane row; fleeing a
            # guess of where the neighbour is, the least-violating command could meet it
            out.u, out.fallback = np.clip(np.zeros(2), self.u_min, self.u_max), "stop"
        values = {"path_error": float(np.hypot(*e)),
                  "goals_reached": float(self.gamma >= self.path.length), "mu": out.mu,
                  "neighbours_stale": float(len(stale)),
                  "fallback_mode": FALLBACK_MODES[out.fallback]}
        if vrows:
            values["barrier_min_vehicle"] = min(r.h for r in vrows)
        if lrows:
            values["barrier_min_lane"] = min(r.h for r in lrows)
        rows = vrows + lrows
        values["lanes_active"] = float(sum(rows[k].kind == "lane" for k in out.active))
        qp = QPReport(status=out.status, solve_us=out.solve_us,
                      active=[rows[k].id for k in out.active if rows[k].kind == "vehicle"],
                      fallback=out.status == "fallback")
        result = ControlOutput(u=out.u, gamma=self.gamma, gamma_dot=gamma_dot, values=values,
                               qp=qp)
        self.gamma += gamma_dot * obs.dt
        return result

    def _hold(self, e: np.ndarray, unheard: int) -> ControlOutput:
        """Stop (the documented safe command) while a neighbour's position is unknown."""
        u = np.clip(np.zeros(2), self.u_min, self.u_max)
        return ControlOutput(u=u, gamma=self.gamma, gamma_dot=0.0,
                             values={"path_error": float(np.hypot(*e)), "mu": 0.0,
                                     "neighbours_stale": float(unheard),
                                     "fallback_mode": FALLBACK_MODES["stop"]},
                             qp=QPReport(status="fallback", solve_us=0.0, active=[],
                                         fallback=True))
