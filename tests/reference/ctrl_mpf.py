"""Moving path following controllers (thesis ch. 3): nominal MPF, RMPF-FOSM, RMPF-FOSM-DO.

Each follower tracks a path given in the target frame (3.27) (vehicle `path`, e.g. a circle of
radius 25 m centred on the target), estimates the target's velocities with the KF (3.28) from the
delivered reports, coordinates its path variable with its neighbours by (3.23), and applies the
turning override and the actuator saturation of sec. 3.3. Parameters: docs/mpf.md.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.controller import ControlOutput, Observation
from agents.params import controller_params, param
from shoal.errors import ScenarioError
from shoal.geometry.paths import path_from_table

from .cmpf import (
    consensus_from_messages,
    error_correction,
    path_variable_rate,
    rotation_correction,
)
from .mpf import (
    mpf_error,
    rmpf_law,
    saturate,
    total_disturbance,
    turning_override,
    virtual_point,
)
from .observers import ObserverGains, ObserverState, observer_step
from .target_kf import TargetKF, TargetKFConfig


class MovingPathFollowing:
    """Shared machinery; subclasses fix `robust` (sliding term) and `observer` (DO)."""

    robust = False
    observer = False

    def __init__(self, vehicle: dict[str, Any], scenario: dict[str, Any], key: str) -> None:
        p = controller_params(vehicle, scenario)
        pk = f"{key}.params"
        world = scenario.get("world", {})
        self.id = int(vehicle["id"])
        self.kp = np.diag(param(p, "kp", [0.2, 0.2], pk))
        self.eps = param(p, "eps", [1.0, 0.0], pk)
        self.v_d = param(p, "v_d", 1.0, pk)
        self.k_e = param(p, "k_e", 2.0, pk)
        self.k_c = param(p, "k_c", 0.1, pk)
        self.rho = param(p, "rho", 0.2, pk) if self.robust else 0.0
        self.eps_w = param(p, "eps_w", 0.5, pk)
        self.v_c = param(p, "v_c", 1.7, pk)
        self.omega_c = param(p, "omega_c", 1.0, pk)
        self.use_override = param(p, "override", True, pk)
        self.v_max = param(p, "v_max", float(world.get("v_max", 1.7)), pk)
        self.v_min = param(p, "v_min", float(world.get("v_min", -1.7)), pk)
        self.omega_max = param(p, "omega_max", float(world.get("omega_max", 1.0)), pk)
        rise = param(p, "do_rise_time", 20.0, pk)
        rise_h = param(p, "do_rise_time_heading", rise, pk)
        kf = TargetKFConfig(
            accel_var=tuple(param(p, "kf_accel_var", [0.1, 0.1], pk)),
            alpha_var=param(p, "kf_alpha_var", 1e-4, pk),
            meas_var=tuple(param(p, "kf_meas_var", [0.1, 0.1], pk)),
            heading_var=param(p, "kf_heading_var", 1e-4, pk),
            p0_std=tuple(param(p, "kf_p0_std", [2.0, 1.0, 0.1, 0.1], pk)),
            timeout=param(p, "target_timeout", 10.0, pk))
        self.topology = self._topology(p.get("topology", "all"), f"{pk}.topology")
        self._check(pk, kf, rise, rise_h)
        self.gains = ObserverGains.from_rise_time(rise, rise_h)
        if "path" not in vehicle:
            raise ScenarioError(f"{key}.path", "required: the path in the target frame (3.27)")
        self.path = path_from_table(vehicle["path"], f"{key}.path")
        self.gamma = float(vehicle.get("gamma0", 0.0))
        targets = scenario.get("targets") or []
        prior = targets[0].get("start") if targets and isinstance(targets[0], dict) else None
        self.kf = TargetKF(kf, np.asarray(prior, float) if _is_pose(prior) else None)
        self.do: ObserverState | None = None
        self.u_prev = np.zeros(2)

    def _check(self, pk: str, kf: TargetKFConfig, rise: float, rise_h: float) -> None:
        if self.eps[0] == 0:
            raise ScenarioError(f"{pk}.eps", "eps_x must be non-zero (Delta_eps singular, 2.25)")
        positive = {"kp": min(np.diag(self.kp)), "eps_w": self.eps_w, "v_c": self.v_c,
                    "omega_c": self.omega_c, "do_rise_time": rise,
                    "do_rise_time_heading": rise_h, "target_timeout": kf.timeout,
                    "kf_alpha_var": kf.alpha_var, "kf_heading_var": kf.heading_var,
                    "kf_accel_var": min(kf.accel_var), "kf_meas_var": min(kf.meas_var),
                    "kf_p0_std": min(kf.p0_std), "omega_max": self.omega_max}
        for name, val in positive.items():
            if not val > 0:
                raise ScenarioError(f"{pk}.{name}", "must be positive")
        for name, val in {"k_e": self.k_e, "k_c": self.k_c, "rho": self.rho}.items():
            if val < 0:
                raise ScenarioError(f"{pk}.{name}", "must be >= 0")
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
        pose = np.asarray(obs.pose, float)
        # Target estimate: KF (3.28) predicted every step, updated on a new report.
        self.kf.predict(obs.dt)
        if obs.target is not None and obs.new_target:
            self.kf.update(obs.target.pose, obs.target.t_rx, obs.target.seq)
        tgt = self.kf.estimate(obs.t)
        psi, psi_t = float(pose[2]), float(tgt.pose[2])
        # Virtual point (3.1) and MPF error (3.3).
        p_d_t = self.path.point(self.gamma)
        grad_t = self.path.tangent(self.gamma)
        e = mpf_error(pose, self.eps, virtual_point(tgt.pose[:2], psi_t, p_d_t))
        # Path variable dynamics (3.4)-(3.5), (3.20)-(3.23).
        g_e = error_correction(e, psi, psi_t, grad_t, self.k_e)
        g_omega = rotation_correction(p_d_t, grad_t, tgt.omega)
        msgs = {j: (n.gamma, n.t) for j, n in obs.neighbours.items()}
        v_r = consensus_from_messages(self.id, self.gamma, obs.t, msgs, self.topology,
                                      self.k_c, self.v_d)
        gamma_dot = path_variable_rate(self.v_d, v_r, g_e, g_omega)
        # Disturbance estimate of the DO (3.14)-(3.15), in the body frame (3.16).
        d_hat_body = None
        if self.observer:
            if self.do is None:
                self.do = ObserverState.start(pose)
            d_hat_body = total_disturbance(psi, self.eps, self.do.d_v_hat, self.do.d_omega_hat)
        u_law, w = rmpf_law(e, psi, psi_t, p_d_t, grad_t, gamma_dot, tgt.v, tgt.omega, self.kp,
                            self.eps, self.rho, self.eps_w, d_hat_body)
        override = self.use_override and u_law[0] < 0
        u = turning_override(e, self.eps, self.v_c, self.omega_c) if override else u_law
        u = saturate(u, self.v_min, self.v_max, self.omega_max)
        d_v = self.do.d_v_hat if self.do is not None else np.zeros(2)
        d_w = self.do.d_omega_hat if self.do is not None else 0.0
        values = {"mpf_error": float(np.hypot(*e)), "e_x": float(e[0]), "e_y": float(e[1]),
                  "w_x": float(w[0]), "w_y": float(w[1]), "d_hat_x": float(d_v[0]),
                  "d_hat_y": float(d_v[1]), "d_hat_omega": float(d_w), "v_r": v_r, "g_e": g_e,
                  "g_omega": g_omega, "override": float(override),
                  "target_fixed": float(tgt.fixed), "target_est_x": float(tgt.pose[0]),
                  "target_est_y": float(tgt.pose[1]), "target_est_vx": float(tgt.v[0]),
                  "target_est_vy": float(tgt.v[1]), "target_est_omega": tgt.omega,
                  "v_law": float(u_law[0]), "omega_law": float(u_law[1])}
        out = ControlOutput(u=u, gamma=self.gamma, gamma_dot=gamma_dot, values=values)
        if self.do is not None:
            self.do = observer_step(self.do, pose, u, self.gains, obs.dt)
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
