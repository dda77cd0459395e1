"""Moving path following controllers (thesis ch. 3): nominal MPF, RMPF-FOSM, RMPF-FOSM-DO.

Each follower tracks a path given in the target frame (3.27) (vehicle `path`, e.g. a circle of
radius 25 m centred on the target), estimates the target's velocities with the KF (3.28) from the
delivered reports, coordinates its path variable with its neighbours by (3.23), and applies the
turning override and the actuator saturation of sec. 3.3. Parameters: docs/mpf.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from agents.controller import ControlOutput, Observation
from agents.params import (
    controller_params,
    from_scenario,
    non_negative,
    positive,
    read_params,
    same_as,
    spec_field,
)
from shoal.control.cmpf import (
    consensus_from_messages,
    error_correction_xy,
    neighbour_set,
    path_variable_rate,
    rotation_correction_xy,
)
from shoal.control.mpf import (
    mpf_error_xy,
    rmpf_law_xy,
    saturate_xy,
    total_disturbance_xy,
    turning_override_xy,
    virtual_point_xy,
)
from shoal.control.observers import ObserverGains, ObserverState, observer_step
from shoal.control.target_kf import TargetKF, TargetKFConfig
from shoal.errors import ScenarioError
from shoal.geometry.paths import path_from_table


@dataclass(frozen=True)
class MpfParams:
    """Parameters of "nominal", "fosm" and "fosm-do" (docs/mpf.md, docs/scenarios.md)."""

    kp: np.ndarray = positive([0.2, 0.2])  # diag K_p of the MPF law (3.8)
    eps: np.ndarray = spec_field([1.0, 0.0])  # offset point (2.23), m
    v_d: float = spec_field(1.0)  # m/s, path-variable reference speed (3.4)
    k_e: float = non_negative(2.0)  # error correction gain (3.5)
    k_c: float = non_negative(0.1)  # consensus gain (3.20)
    rho: float = non_negative(0.2)  # FOSM sliding gain (3.11); fosm and fosm-do only
    eps_w: float = positive(0.5)  # boundary layer of the sliding term (3.11)
    v_c: float = positive(1.7)  # override limits of the virtual command
    omega_c: float = positive(1.0)
    override: bool = spec_field(True)
    v_max: float = from_scenario("world.v_max")
    v_min: float = from_scenario("world.v_min")
    omega_max: float = from_scenario("world.omega_max", "positive")
    do_rise_time: float = positive(20.0)  # s, disturbance observer (3.14) rise time
    do_rise_time_heading: float = same_as("do_rise_time", "positive")  # (3.15)
    kf_accel_var: np.ndarray = positive([0.1, 0.1])  # target KF (3.28)
    kf_alpha_var: float = positive(1e-4)
    kf_meas_var: np.ndarray = positive([0.1, 0.1])
    kf_heading_var: float = positive(1e-4)
    kf_p0_std: np.ndarray = positive([2.0, 1.0, 0.1, 0.1])
    target_timeout: float = positive(10.0)  # s without a report: the estimate is stale


class MovingPathFollowing:
    """Shared machinery; subclasses fix `robust` (sliding term) and `observer` (DO)."""

    coordinated = True  # traits read by the vehicle loop (agents/controller.py)
    resync = True

    robust = False
    observer = False

    def __init__(self, vehicle: dict[str, Any], scenario: dict[str, Any], key: str) -> None:
        pk = f"{key}.params"
        p = read_params(MpfParams, vehicle, scenario, key)
        self.id = int(vehicle["id"])
        self.kp, self.eps, self.v_d, self.k_e, self.k_c = np.diag(p.kp), p.eps, p.v_d, p.k_e, p.k_c
        self.rho = p.rho if self.robust else 0.0
        self.eps_w, self.v_c, self.omega_c = p.eps_w, p.v_c, p.omega_c
        self.use_override = p.override
        self.v_max, self.v_min, self.omega_max = p.v_max, p.v_min, p.omega_max
        rise, rise_h = p.do_rise_time, p.do_rise_time_heading
        kf = TargetKFConfig(
            accel_var=tuple(p.kf_accel_var), alpha_var=p.kf_alpha_var,
            meas_var=tuple(p.kf_meas_var), heading_var=p.kf_heading_var,
            p0_std=tuple(p.kf_p0_std), timeout=p.target_timeout)
        topology = controller_params(vehicle, scenario).get("topology", "all")
        self.topology = self._topology(topology, f"{pk}.topology")
        # whose PathInfo this controller uses (None: every vehicle's); the vehicle process
        # subscribes to those keys only
        self.path_sources: set[int] | None = None if self.topology == "all" else \
            neighbour_set(self.id, self.topology, (v["id"] for v in scenario["vehicles"]))
        self._check(pk)
        self.gains = ObserverGains.from_rise_time(rise, rise_h)
        if "path" not in vehicle:
            raise ScenarioError(f"{key}.path", "required: the path in the target frame (3.27)")
        self.path = path_from_table(vehicle.get("path", {}), f"{key}.path")
        self.gamma = float(vehicle.get("gamma0", 0.0))
        targets = scenario.get("targets") or []
        prior = targets[0].get("start") if targets and isinstance(targets[0], dict) else None
        self.kf = TargetKF(kf, np.asarray(prior, float) if _is_pose(prior) else None)
        self.do: ObserverState | None = None
        self.u_prev = np.zeros(2)
        self._eps_x, self._eps_y = float(self.eps[0]), float(self.eps[1])
        self._kp = tuple(float(k) for k in self.kp.ravel())  # (K11, K12, K21, K22)

    def _check(self, pk: str) -> None:
        """What the field bounds of MpfParams cannot say."""
        if self.eps[0] == 0:
            raise ScenarioError(f"{pk}.eps", "eps_x must be non-zero (Delta_eps singular, 2.25)")
        if not self.v_min < self.v_max:
            raise ScenarioError(f"{pk}.v_min", "must be below v_max")

    @staticmethod
    def _topology(val: Any, key: str) -> str | list[list[int]]:
        if val == "all":
            return "all"
        if isinstance(val, list) and all(
                isinstance(e, list) and len(e) == 2
                and all(isinstance(i, int) and not isinstance(i, bool) for i in e) for e in val):
            return [list(e) for e in val]
        raise ScenarioError(key, "expected \"all\" or a list of [id, id] edges")

    def step(self, obs: Observation) -> ControlOutput:
        # plain floats throughout: numpy costs more than the math on 2-vectors
        x, y, psi = np.asarray(obs.pose, float).tolist()
        # Target estimate: KF (3.28) predicted every step, updated on a new report.
        self.kf.predict(obs.dt)
        if obs.target is not None and obs.new_target:
            self.kf.update(obs.target.pose, obs.target.t_rx, obs.target.seq)
        tx, ty, psi_t, tvx, tvy, omega_t, fixed = self.kf.estimate_xy(obs.t)
        # Virtual point (3.1) and MPF error (3.3).
        pdx, pdy = self.path.point(self.gamma).tolist()
        gx, gy = self.path.tangent(self.gamma).tolist()
        vx, vy = virtual_point_xy(tx, ty, psi_t, pdx, pdy)
        e_x, e_y = mpf_error_xy(x, y, psi, self._eps_x, self._eps_y, vx, vy)
        # Path variable dynamics (3.4)-(3.5), (3.20)-(3.23).
        g_e = error_correction_xy(e_x, e_y, psi, psi_t, gx, gy, self.k_e)
        g_omega = rotation_correction_xy(pdx, pdy, gx, gy, omega_t)
        msgs = {j: (n.gamma, n.t) for j, n in obs.neighbours.items()}
        v_r = consensus_from_messages(self.id, self.gamma, obs.t, msgs, self.topology,
                                      self.k_c, self.v_d)
        gamma_dot = path_variable_rate(self.v_d, v_r, g_e, g_omega)
        # Disturbance estimate of the DO (3.14)-(3.15), in the body frame (3.16).
        d_hat_body = None
        d_v, d_w = (0.0, 0.0), 0.0
        if self.observer:
            if self.do is None:
                self.do = ObserverState.start(np.array([x, y, psi]))
            d_v, d_w = self.do.d_v_hat.tolist(), self.do.d_omega_hat
            d_hat_body = total_disturbance_xy(psi, self._eps_x, self._eps_y, d_v[0], d_v[1],
                                              d_w)
        v_law, w_law, w_x, w_y = rmpf_law_xy(e_x, e_y, psi, psi_t, pdx, pdy, gx, gy,
                                             gamma_dot, tvx, tvy, omega_t, self._kp,
                                             self._eps_x, self._eps_y, self.rho, self.eps_w,
                                             d_hat_body)
        override = self.use_override and v_law < 0
        v, w = turning_override_xy(e_y, self._eps_y, self.v_c, self.omega_c) if override \
            else (v_law, w_law)
        u = np.array(saturate_xy(v, w, self.v_min, self.v_max, self.omega_max))
        values = {"mpf_error": math.hypot(e_x, e_y), "e_x": e_x, "e_y": e_y,
                  "w_x": w_x, "w_y": w_y, "d_hat_x": float(d_v[0]), "d_hat_y": float(d_v[1]),
                  "d_hat_omega": float(d_w), "v_r": v_r, "g_e": g_e, "g_omega": g_omega,
                  "override": float(override), "target_fixed": float(fixed),
                  "target_est_x": tx, "target_est_y": ty, "target_est_vx": tvx,
                  "target_est_vy": tvy, "target_est_omega": omega_t,
                  "v_law": v_law, "omega_law": w_law}
        out = ControlOutput(u=u, gamma=self.gamma, gamma_dot=gamma_dot, values=values)
        if self.do is not None:
            self.do = observer_step(self.do, (x, y, psi), u, self.gains, obs.dt)
        self.gamma += gamma_dot * obs.dt
        self.u_prev = u
        return out


def _is_pose(val: Any) -> bool:
    return isinstance(val, list) and len(val) == 3 and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in val)


class NominalMPF(MovingPathFollowing):
    """Law (3.9) with rho = 0 and no disturbance estimate."""


class RmpfFosm(MovingPathFollowing):
    """RMPF-FOSM (3.9)-(3.10): sliding term with boundary layer eps_w."""

    robust = True


class RmpfFosmDo(MovingPathFollowing):
    """RMPF-FOSM-DO (3.14)-(3.17): sliding term plus the disturbance observers."""

    robust = True
    observer = True
