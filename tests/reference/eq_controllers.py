"""Controllers of ch. 5, each a pure function of the state, all QPs through solve_qp:

  nominal_control   CLF-CBF QP (2.41) with V = sqrt(2 calV/alpha)
  safety_filter     multi-CBF safety filter (2.40) around a nominal input
  AdaptiveCLF       compatible-CLF shape adaptation (5.131)-(5.133)
  RotatingCLF       rotating non-radial CLF, QP (5.113), 2-D integrator (f = 0, g = I)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.linalg import sqrtm

from shoal.equilibria.functions import Linear
from shoal.equilibria.generalised_qp import GeneralisedQP, solve_generalised_qp
from shoal.equilibria.problem import QuadraticProblem

from .qp import solve_qp


class ControlFailure(RuntimeError):
    """A controller QP without a solution (status in the message)."""


def nominal_control(problem: QuadraticProblem, x: np.ndarray,
                    H: np.ndarray | None = None) -> np.ndarray:
    sol = solve_generalised_qp(problem.generalised_qp(H), x)
    if sol.u is None:
        raise ControlFailure(f"CLF-CBF QP: {sol.status}")
    return sol.u


def safety_filter(problem: QuadraticProblem, u_nom: Callable[[np.ndarray], np.ndarray],
                  x: np.ndarray) -> np.ndarray:
    """(2.40): min |u - u_nom|^2 s.t. the CBF rows; the V = 0 case of (5.1)."""
    base = problem.generalised_qp()
    qp = GeneralisedQP(base.system, None, base.cbfs, betas=base.betas, u_nom=u_nom)
    sol = solve_generalised_qp(qp, x)
    if sol.u is None:
        raise ControlFailure(f"safety filter: {sol.status}")
    return sol.u


def _flat(L: np.ndarray) -> np.ndarray:
    """L^-1 of (5.131): the n(n+1)/2 unique entries of a symmetric matrix."""
    return L[np.triu_indices(L.shape[0])]


def _unflat(pi: np.ndarray, n: int) -> np.ndarray:
    L = np.zeros((n, n))
    L[np.triu_indices(n)] = pi
    return L + np.triu(L, 1).T


@dataclass(frozen=True)
class AdaptiveCLF:
    """(5.131) V(x, pi) = 0.5 |L(pi) dx|^2, (5.133) pi_dot = -kappa (pi - pi_ref(t)),
    pi_ref = L^-1(sqrt(H_Vi)) while x is in Omega_i (only CBF i active with the reference CLF,
    (5.132)), L^-1(sqrt(H_Vr)) otherwise. The d V/d pi term is ignored, as in the thesis."""

    problem: QuadraticProblem
    compatible: tuple[np.ndarray, ...]  # H_Vi per CBF, from (5.130)
    kappa: float = 5.0

    def initial_state(self, x: np.ndarray) -> np.ndarray:
        return np.concatenate([x, _flat(np.real(sqrtm(self.problem.clf_hessian)))])

    def region(self, x: np.ndarray) -> int | None:
        """i if x is in Omega_i of (5.132), else None."""
        sol = solve_generalised_qp(self.problem.generalised_qp(), x)
        if sol.u is None or sol.active.sum() != 1:
            return None
        return int(np.flatnonzero(sol.active)[0])

    def rhs(self, z: np.ndarray) -> np.ndarray:
        n = self.problem.n
        x, pi = z[:n], z[n:]
        L = _unflat(pi, n)
        u = nominal_control(self.problem, x, L @ L)
        i = self.region(x)
        H_ref = self.problem.clf_hessian if i is None else self.compatible[i]
        pi_ref = _flat(np.real(sqrtm(H_ref)))
        xdot = self.problem.A @ (x - self.problem.clf_center) + self.problem.B @ u
        return np.concatenate([xdot, -self.kappa * (pi - pi_ref)])


def _sigma(kind: str, h: float) -> tuple[float, float]:
    """sigma(h) of (5.112) and its derivative."""
    if kind == "exp":
        s = np.exp(-h * h)
        return s, -2.0 * h * s
    s = 1.0 / (1.0 + h * h)
    return s, -2.0 * h * s * s


_J = np.array([[0.0, 1.0], [-1.0, 0.0]])  # c = a' J b = a1 b2 - a2 b1
_S = np.array([[0.0, -1.0], [1.0, 0.0]])  # S(omega) = omega _S for n = 2


@dataclass(frozen=True)
class RotatingCLF:
    """Sec. 5.2, n = 2, f = 0, g = I. State (x, theta) with Q = R(theta), Q_dot = Q S(omega).
    (5.108) V = V_r(Q x) = 0.5 x' Q' H_r Q x (the quadratic used directly, as in sec. 5.2.2);
    (5.110) D = 0.5 grad V' P^s_{grad h} grad V = 0.5 (grad h x grad V)^2 in 2-D;
    (5.112) h_D = sigma(h) (D - eps); QP (5.113) over (u, omega, delta)."""

    H_r: np.ndarray
    center: np.ndarray  # obstacle centre
    radius: float
    p1: float = 5.0
    p2: float = 5.0
    alpha: float = 1.0
    beta: float = 1.0
    eps: float = 0.1
    sigma: str = "exp"
    omega_eps: float = 0.5  # virtual rotation while D ~ 0 (remark after Thm 5.2.1)

    def parts(self, x: np.ndarray, theta: float) -> dict[str, np.ndarray | float]:
        c, s = np.cos(theta), np.sin(theta)
        R = np.array([[c, -s], [s, c]])
        Mq = R.T @ self.H_r @ R
        dM = _S.T @ Mq + Mq @ _S  # d(Q' H Q)/d theta with Q_dot = Q S
        V = 0.5 * x @ Mq @ x
        gV = Mq @ x
        dV = 0.5 * x @ dM @ x
        gh = x - self.center
        h = 0.5 * gh @ gh - 0.5 * self.radius**2
        cr = gh @ _J @ gV
        D = 0.5 * cr * cr
        gD = cr * (_J @ gV - Mq @ _J @ gh)  # d cr/dx = J gV + M' J' gh
        dD = cr * (gh @ _J @ dM @ x)
        sg, dsg = _sigma(self.sigma, h)
        hD = sg * (D - self.eps)
        ghD = sg * gD + dsg * (D - self.eps) * gh
        return {"V": V, "gV": gV, "dV": dV, "h": h, "gh": gh, "D": D, "gD": gD, "dD": dD,
                "hD": hD, "ghD": ghD, "dhD": sg * dD}

    def control(self, x: np.ndarray, theta: float) -> tuple[np.ndarray, float]:
        q = self.parts(x, theta)
        if q["D"] < 1e-10:
            return np.zeros(2), self.omega_eps
        P = 2.0 * np.diag([1.0, 1.0, self.p1, self.p2])
        G = np.array([
            [*q["gV"], q["dV"], -1.0],  # (CLF) grad V' u + dV/dtheta omega - delta <= -alpha V
            [*(-q["gh"]), 0.0, 0.0],  # (CBF1) -grad h' u <= beta h
            [*(-q["ghD"]), -q["dhD"], 0.0],  # (CBF2) -(grad h_D' u + dh_D omega) <= beta h_D
        ])
        h_u = np.array([-self.alpha * q["V"], self.beta * q["h"], self.beta * q["hD"]])
        norms = np.linalg.norm(G, axis=1)  # the fix of shoal/equilibria/controllers.py
        norms[norms == 0.0] = 1.0
        res = solve_qp(P, np.zeros(4), G / norms[:, None], h_u / norms)
        if res.x is None:
            return np.zeros(2), self.omega_eps
        return res.x[:2], float(res.x[2])

    def rhs(self, z: np.ndarray) -> np.ndarray:
        u, omega = self.control(z[:2], float(z[2]))
        return np.array([u[0], u[1], omega])


def rotating_from_problem(problem: QuadraticProblem, opts: dict) -> RotatingCLF:
    if problem.n != 2 or problem.kind != "driftless" or not np.allclose(problem.B, np.eye(2)):
        raise ValueError("the rotating controller is implemented for the 2-D integrator only")
    H_h = problem.cbf_hessians[0]
    if len(problem.cbf_hessians) != 1 or not np.allclose(H_h, H_h[0, 0] * np.eye(2)):
        raise ValueError("the rotating controller needs exactly one circular CBF")
    return RotatingCLF(problem.clf_hessian, problem.cbf_centers[0], 1.0 / np.sqrt(H_h[0, 0]),
                       opts["p1"], opts["p2"], problem.alpha, problem.beta(0), opts["eps"],
                       opts["sigma"], opts["omega_eps"])


__all__ = ["AdaptiveCLF", "ControlFailure", "Linear", "RotatingCLF", "nominal_control",
           "rotating_from_problem", "safety_filter"]
