"""CLF-CBF controllers of thesis ch. 5 for an integrator vehicle (u = [ux, uy], x_dot = u).

Obstacles: the controller parameter `obstacles` (in [controller] or the vehicle's `params`), a
list of tables `{center = [x, y], axes = [a, b], angle}` (angle in rad, default 0), each the CBF
h = 0.5 d' H d - 0.5 with H = R diag(1/a^2, 1/b^2) R' (5.116). They are the controller's model
of the obstacles, known a priori; the scenario's top-level [[obstacles]] are the world's obstacle
vessels (simworld/perception.py), which these controllers do not use.
Goal: the vehicle's `goals[0]`, the CLF centre. Parameters (controller/params): `clf_hessian`
(2x2, default [[1, 0], [0, 1]]), `p`, `alpha`, `beta`, `kappa` (adaptive), `p1`, `p2`, `eps`
(rotating), `u_max` (per-axis clip, default world.u_max). docs/equilibria.md documents them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.controller import ControlOutput, Observation, QPReport
from agents.params import controller_params, param
from shoal.equilibria.cache import cached_compatible_hessian
from shoal.equilibria.generalised_qp import solve_generalised_qp
from shoal.equilibria.problem import QuadraticProblem
from shoal.errors import ScenarioError

from .eq_controllers import AdaptiveCLF, ControlFailure, RotatingCLF


def obstacle_hessian(axes: np.ndarray, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    R = np.array([[c, -s], [s, c]])
    return R @ np.diag(1.0 / axes**2) @ R.T


OBSTACLE_KEYS = {"center", "axes", "angle"}


def _problem(vehicle: dict[str, Any], key: str, p: dict[str, Any]) -> QuadraticProblem:
    goals = vehicle.get("goals")
    if not isinstance(goals, list) or not goals:
        raise ScenarioError(f"{key}.goals", "the CLF controllers need goals = [[x, y]]")
    goal = np.asarray(param({"g": goals[0]}, "g", [0.0, 0.0], f"{key}.goals"), float)
    pk = f"{key}.params"
    obstacles = p.get("obstacles", [])
    if not isinstance(obstacles, list):
        raise ScenarioError(f"{pk}.obstacles", "expected a list of {center, axes, angle} tables")
    hs, cs = [], []
    for i, ob in enumerate(obstacles):
        ok = f"{pk}.obstacles[{i}]"
        if not isinstance(ob, dict):
            raise ScenarioError(ok, "expected a table {center, axes, angle}")
        unknown = sorted(set(ob) - OBSTACLE_KEYS)
        if unknown:
            raise ScenarioError(f"{ok}.{unknown[0]}", "unknown key (center, axes, angle)")
        if "center" not in ob or "axes" not in ob:
            raise ScenarioError(ok, "needs center = [x, y] and axes = [a, b]")
        center = np.asarray(param(ob, "center", [0.0, 0.0], ok), float)
        axes = np.asarray(param(ob, "axes", [1.0, 1.0], ok), float)
        if np.any(axes <= 0):
            raise ScenarioError(f"{ok}.axes", "must be > 0")
        hs.append(obstacle_hessian(axes, param(ob, "angle", 0.0, ok)))
        cs.append(center)
    H = np.asarray(param(p, "clf_hessian", [[1.0, 0.0], [0.0, 1.0]], f"{key}.params"), float)
    if not np.allclose(H, H.T) or np.min(np.linalg.eigvalsh(H)) <= 0:
        raise ScenarioError(f"{key}.params.clf_hessian", "must be symmetric positive definite")
    beta = param(p, "beta", 1.0, pk)
    return QuadraticProblem("driftless", np.zeros((2, 2)), np.eye(2), H, goal, tuple(hs),
                            tuple(cs), param(p, "p", 1.0, pk), param(p, "alpha", 1.0, pk),
                            (beta,) * len(hs))


class _Base:
    def __init__(self, vehicle: dict[str, Any], scenario: dict[str, Any], key: str) -> None:
        p = controller_params(vehicle, scenario)
        self.problem = _problem(vehicle, key, p)
        world = scenario.get("world", {})
        self.u_max = param(p, "u_max", float(world.get("u_max", 5.0)), f"{key}.params")
        self.params = p
        self.key = key

    def _out(self, u: np.ndarray | None, x: np.ndarray, status: str, solve_us: float = 0.0,
             active: list[int] | None = None) -> ControlOutput:
        fallback = u is None
        u = np.zeros(2) if u is None else np.clip(u, -self.u_max, self.u_max)
        hmin = float(self.problem.barrier_values(x).min()) if self.problem.cbf_hessians else 1.0
        return ControlOutput(u=u, gamma=0.0, gamma_dot=0.0,
                             values={"goal_distance": float(np.linalg.norm(
                                 x - self.problem.clf_center)), "min_barrier": hmin},
                             qp=QPReport("fallback" if fallback else status, solve_us,
                                         active or [], fallback=fallback))


class ClfNominal(_Base):
    """CLF-CBF QP (2.41); fallback u = 0 when the QP fails."""

    def step(self, obs: Observation) -> ControlOutput:
        x = np.asarray(obs.pose[:2], float)
        if np.linalg.norm(x - self.problem.clf_center) < 1e-9:
            return self._out(np.zeros(2), x, "solved")
        sol = solve_generalised_qp(self.problem.generalised_qp(), x)
        return self._out(sol.u, x, sol.status, 0.0, [int(i) for i in np.flatnonzero(sol.active)])


class ClfAdaptive(_Base):
    """Adaptive compatible CLF (5.131)-(5.133); pi integrated with the control step dt.
    The compatible Hessians (5.130) come from shoal.equilibria.cache (seconds per obstacle
    the first time a geometry is seen, then read back by the agent process)."""

    def __init__(self, vehicle: dict[str, Any], scenario: dict[str, Any], key: str) -> None:
        super().__init__(vehicle, scenario, key)
        pr = self.problem
        Hs = tuple(cached_compatible_hessian(pr, i) for i in range(len(pr.cbf_hessians)))
        self.law = AdaptiveCLF(pr, Hs, param(self.params, "kappa", 5.0, f"{key}.params"))
        self.z: np.ndarray | None = None

    def step(self, obs: Observation) -> ControlOutput:
        x = np.asarray(obs.pose[:2], float)
        if self.z is None:
            self.z = self.law.initial_state(x)
        if np.linalg.norm(x - self.problem.clf_center) < 1e-9:
            return self._out(np.zeros(2), x, "solved")
        self.z[:2] = x
        try:
            zdot = self.law.rhs(self.z)
        except ControlFailure:
            return self._out(None, x, "infeasible")
        self.z[2:] += obs.dt * zdot[2:]
        return self._out(zdot[:2], x, "solved")


class ClfRotating(_Base):
    """Rotating non-radial CLF (5.108)-(5.113), one circular obstacle; theta integrated."""

    def __init__(self, vehicle: dict[str, Any], scenario: dict[str, Any], key: str) -> None:
        super().__init__(vehicle, scenario, key)
        pr = self.problem
        if len(pr.cbf_hessians) != 1 or not np.allclose(pr.cbf_hessians[0],
                                                        pr.cbf_hessians[0][0, 0] * np.eye(2)):
            raise ScenarioError(f"{key}.params.obstacles",
                                "clf_rotating needs exactly one circular obstacle")
        pk = f"{key}.params"
        self.law = RotatingCLF(pr.clf_hessian, pr.cbf_centers[0] - pr.clf_center,
                               1.0 / np.sqrt(pr.cbf_hessians[0][0, 0]), param(self.params, "p1",
                               5.0, pk), param(self.params, "p2", 5.0, pk), pr.alpha, pr.beta(0),
                               param(self.params, "eps", 0.1, pk))
        self.theta = 0.0

    def step(self, obs: Observation) -> ControlOutput:
        x = np.asarray(obs.pose[:2], float)
        u, omega = self.law.control(x - self.problem.clf_center, self.theta)
        self.theta += obs.dt * omega
        return self._out(u, x, "solved")
