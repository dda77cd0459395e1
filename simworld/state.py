"""The true state of the fleet and its targets, the disturbances acting on it, and one control
period of integration (pure numpy; the world process owns one and publishes what it measures).

Vehicles are rows 0..n-1 of `x` = [x, y, psi, v_f, omega] (or [x, y, 0, vx, vy] for
integrators), targets the rows after them; currents and gusts drift vehicles only (2.20).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from simworld.dynamics import FleetModel, GaussMarkovGust
from simworld.target import target_from_table


class TrueState:
    def __init__(self, scenario: dict[str, Any]) -> None:
        sc, w = scenario, scenario["world"]
        self.world = w
        self.ids = [v["id"] for v in sc["vehicles"]]
        self.targets = [target_from_table(t, f"targets[{i}]") for i, t in enumerate(sc["targets"])]
        self.target_ids = [int(t.get("id", i + 1)) for i, t in enumerate(sc["targets"])]
        n, m = len(self.ids), len(self.targets)
        self.n = n
        starts = [v["start"] for v in sc["vehicles"]] + [
            list(t["start"]) + [0.0] * (3 - len(t["start"])) for t in sc["targets"]]
        self.x = np.zeros((n + m, 5))
        self.x[:, :3] = np.asarray(starts, float).reshape(n + m, 3)
        integ = np.array([v["model"] == "integrator" for v in sc["vehicles"]] + [False] * m)
        self.model = FleetModel(integ, w["v_min"], w["v_max"], w["omega_max"], w["u_max"],
                                w["autopilot_tau"])
        # one generator for measurement noise and gusts, in this order every tick (seeded)
        self.rng = np.random.default_rng(int(sc["run"]["seed"]))
        self.gust = GaussMarkovGust(w["gust_sigma"], w["gust_tau"], self.rng)
        self.current = np.asarray(w["current"], float)
        self.gusts = np.zeros((n, 2))
        self.d_v = np.zeros((n + m, 2))  # current (+ gusts) on vehicles; targets are not drifted
        self.d_v[:n] = self.current
        self.d_omega = np.zeros(n + m)
        self.d_omega[:n] = w["angular_disturbance"]
        self.u = np.zeros((n + m, 2))  # the command applied to each row

    def measured(self, i: int) -> tuple[list[float], list[float]]:
        """Vehicle row i as its sensors see it: pose with position and heading noise."""
        pose = self.x[i, :3].copy()
        if self.world["noise_position"] > 0:
            pose[:2] += self.rng.normal(0, self.world["noise_position"], 2)
        if self.world["noise_heading"] > 0:
            pose[2] += self.rng.normal(0, self.world["noise_heading"])
        return pose.tolist(), self.x[i, 3:5].tolist()

    def steer_targets(self) -> None:
        """Each target's own guidance (sec. 3.3) sets its command."""
        for j, target in enumerate(self.targets):
            self.u[self.n + j] = target.command(self.x[self.n + j, :3])

    def integrate(self, t: float, dt: float, substeps: int) -> list[tuple[float, np.ndarray]]:
        """One control period of RK4 substeps; returns each substep's (t, true vehicle poses)."""
        h = dt / substeps
        u_sat = self.model.saturate(self.u)
        d_v, d_omega = self.d_v, self.d_omega
        out = []
        for s in range(substeps):
            if self.gust.sigma > 0:
                self.gusts = self.gust.step(self.gusts, h)
                d_v[:self.n] = self.current + self.gusts
            self.x = self.model.step(self.x, u_sat, d_v, d_omega, h)
            out.append((t + (s + 1) * h, self.x[:self.n, :3].copy()))
        return out


class MinSeparation:
    """The smallest true distance between any two vehicle positions seen so far (summary
    `min_separation_m`; the exact ellipse check is SafetyMonitor's)."""

    def __init__(self, n: int) -> None:
        self.i, self.j = np.triu_indices(n, 1)
        self.min = np.inf

    def update(self, positions: np.ndarray) -> None:
        if len(self.i):
            diff = positions[self.i] - positions[self.j]
            self.min = min(self.min, float(np.sqrt((diff * diff).sum(axis=1).min())))

    def value(self) -> float | None:
        return self.min if np.isfinite(self.min) else None
