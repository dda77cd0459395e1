"""In-process RK4 simulation of the closed loops, and a vectorised CLF + one-CBF QP."""

from __future__ import annotations

import numpy as np

from shoal.equilibria.problem import QuadraticProblem


def single_cbf_closed_loop(problem: QuadraticProblem, X: np.ndarray) -> np.ndarray:
    """x_dot of the CLF-CBF QP (2.41) with V = sqrt(2 calV/alpha) and CBF 0, at the rows of X.

    Hand-written (not solve_qp) because it is vectorised over many initial conditions: the QP
    has two rows, so its unique KKT point is found by trying the active sets {}, {CLF}, {CBF},
    {CLF, CBF} with the closed-form multipliers (5.37). Tested against solve_qp."""
    X = np.atleast_2d(X)
    x0, H_V = problem.clf_center, problem.clf_hessian
    H_h, c = problem.cbf_hessians[0], problem.cbf_centers[0]
    B = problem.B
    G = B @ B.T
    p, a, b = problem.p, problem.alpha, problem.beta(0)
    dx = X - x0
    f = dx @ problem.A.T
    cal = 0.5 * np.einsum("ki,ij,kj->k", dx, H_V, dx)
    V = np.sqrt(np.maximum(2 * cal / a, 0.0))
    Vs = np.where(V > 1e-300, V, 1.0)
    gV = (dx @ H_V) / (a * Vs)[:, None]
    gV[V <= 1e-300] = 0.0
    dh = X - c
    h = 0.5 * np.einsum("ki,ij,kj->k", dh, H_h, dh) - 0.5
    gh = dh @ H_h
    FV = np.einsum("ki,ki->k", gV, f) + a * V  # L_fV + alpha(V)
    Fh = np.einsum("ki,ki->k", gh, f) + b * h  # L_fh + beta(h)
    vv = np.einsum("ki,ij,kj->k", gV, G, gV)
    vh = np.einsum("ki,ij,kj->k", gV, G, gh)
    hh = np.einsum("ki,ij,kj->k", gh, G, gh)
    cc = 1.0 / p + vv
    lam0 = np.zeros(len(X))
    lam1 = np.zeros(len(X))
    done = (FV <= 0) & (Fh >= 0)  # nothing active
    l0 = np.maximum(FV, 0.0) / cc  # CLF only
    ok = ~done & (FV > 0) & (Fh - l0 * vh >= 0)
    lam0[ok] = l0[ok]
    done |= ok
    hhs = np.where(hh > 0, hh, 1.0)
    l1 = -Fh / hhs  # CBF only
    ok = ~done & (l1 >= 0) & (FV + l1 * vh <= 0) & (hh > 0)
    lam1[ok] = l1[ok]
    done |= ok
    det = cc * hh - vh**2  # both: [[c, -vh], [-vh, hh]] [l0, l1] = [FV, -Fh]
    dets = np.where(np.abs(det) > 0, det, 1.0)
    l0b = (hh * FV - vh * Fh) / dets
    l1b = (vh * FV - cc * Fh) / dets
    rest = ~done
    lam0[rest] = np.maximum(l0b[rest], 0.0)
    lam1[rest] = np.maximum(l1b[rest], 0.0)
    u = (-lam0[:, None] * gV + lam1[:, None] * gh) @ B  # (5.15) u = B'(-l0 gV + l1 gh)
    return f + u @ B.T


def ended_at(x: np.ndarray, origin: np.ndarray, equilibria: list[np.ndarray], tol: float
             ) -> str | int:
    """'origin', the index of the equilibrium within tol, or 'none'."""
    if np.linalg.norm(x - origin) < tol:
        return "origin"
    for k, e in enumerate(equilibria):
        if np.linalg.norm(x - e) < tol:
            return k
    return "none"
