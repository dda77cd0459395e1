"""The generalised QP (5.1) for control-affine systems x_dot = f(x) + g(x) u.

    min_(u, delta)  (u - u_nom)' H (u - u_nom) + p delta^2                         (5.1)
    s.t.  L_f V + L_g V u <= -alpha(V) + delta                                      (CLF)
          L_f h_i + L_g h_i u >= -beta_i(h_i),  i = 1..N                            (CBFs)

Variables (u, delta); rows of G: the CLF row first, then the CBF rows in order. With no CLF
(clf=None) it is the multi-CBF safety filter (2.40) and delta is dropped; with u_nom = 0 and
H = I it is the CLF-CBF QP (2.41). Every QP goes through shoal.control.qp.solve_qp.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import nnls

from shoal.equilibria.functions import Linear, ScalarField, TransformedCLF

from .qp import solve_qp

Vec = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class ControlAffineSystem:
    """x_dot = f(x) + g(x) u, with Jacobians. g_jac(x)[:, :, k] = dg/dx_k (None: g constant)."""

    f: Vec
    f_jac: Vec
    g: Vec
    g_jac: Vec | None = None
    driftless: bool = False  # f == 0 (Cor. 5.1.6.1 applies if g has full rank)


def lti_system(A: np.ndarray, B: np.ndarray, x0: np.ndarray) -> ControlAffineSystem:
    """(5.117) x_dot = A (x - x0) + B u."""
    A, B, x0 = (np.asarray(a, float) for a in (A, B, x0))
    return ControlAffineSystem(lambda x: A @ (x - x0), lambda x: A, lambda x: B)


def driftless_system(g: np.ndarray) -> ControlAffineSystem:
    """(5.118) x_dot = g u with a constant full-rank g."""
    g = np.asarray(g, float)
    n = g.shape[0]
    return ControlAffineSystem(lambda x: np.zeros(n), lambda x: np.zeros((n, n)), lambda x: g,
                               driftless=True)


@dataclass(frozen=True)
class GeneralisedQP:
    """Problem data of (5.1). u_nom defaults to 0, H to I (the CLF-CBF QP)."""

    system: ControlAffineSystem
    clf: ScalarField | None
    cbfs: tuple[ScalarField, ...]
    p: float = 1.0
    alpha: Linear = field(default_factory=lambda: Linear(1.0))
    betas: tuple[Linear, ...] = ()
    u_nom: Vec | None = None
    u_nom_jac: Vec | None = None
    H: np.ndarray | None = None

    def beta(self, i: int) -> Linear:
        return self.betas[i] if self.betas else Linear(1.0)

    def weight(self, m: int) -> np.ndarray:
        return np.eye(m) if self.H is None else np.asarray(self.H, float)

    def nominal(self, x: np.ndarray, m: int) -> np.ndarray:
        return np.zeros(m) if self.u_nom is None else np.asarray(self.u_nom(x), float)

    def G(self, x: np.ndarray) -> np.ndarray:
        """G = g H^-1 g' (sec. 5.1 notation)."""
        g = self.system.g(x)
        return g @ np.linalg.solve(self.weight(g.shape[1]), g.T)

    def f_nom(self, x: np.ndarray) -> np.ndarray:
        """f_nom = f + g u_nom."""
        g = self.system.g(x)
        return self.system.f(x) + g @ self.nominal(x, g.shape[1])

    def f_nom_jac(self, x: np.ndarray) -> np.ndarray:
        g = self.system.g(x)
        m = g.shape[1]
        J = np.array(self.system.f_jac(x), float)
        if self.u_nom is not None:
            J = J + g @ np.asarray(self.u_nom_jac(x), float)
            if self.system.g_jac is not None:
                J = J + np.einsum("imk,m->ik", self.system.g_jac(x), self.nominal(x, m))
        return J

    def clf_force(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """alpha(V) grad V and its Jacobian = grad and Hessian of the transformed CLF (5.100)."""
        clf = self.clf
        if clf is None:
            n = x.size
            return np.zeros(n), np.zeros((n, n))
        if isinstance(clf, TransformedCLF):
            return clf.hessian @ (x - clf.center), clf.hessian
        v, gv = clf.value(x), clf.grad(x)
        a = self.alpha
        return a.value(v) * gv, a.value(v) * clf.hess(x) + a.deriv(v) * np.outer(gv, gv)


@dataclass
class QPSolution:
    status: str  # solve_qp status
    u: np.ndarray | None
    delta: float
    lam0: float  # CLF multiplier, = p delta (5.16)
    lam: np.ndarray  # CBF multipliers (5.15)
    active: np.ndarray  # bool per CBF row
    clf_active: bool


ACTIVE_TOL = 1e-7


def solve_generalised_qp(qp: GeneralisedQP, x: np.ndarray) -> QPSolution:
    """Solve (5.1) at x and recover the KKT multipliers of its 1/2-scaled form (5.15)-(5.16)."""
    x = np.asarray(x, float)
    g = qp.system.g(x)
    f = qp.system.f(x)
    m = g.shape[1]
    H = qp.weight(m)
    u_nom = qp.nominal(x, m)
    has_clf = qp.clf is not None
    nz = m + int(has_clf)
    P = np.zeros((nz, nz))
    P[:m, :m] = 2.0 * H
    c = np.zeros(nz)
    c[:m] = -2.0 * H @ u_nom
    rows, h_u = [], []
    if has_clf:
        P[m, m] = 2.0 * qp.p
        gv = qp.clf.grad(x)
        rows.append(np.concatenate([gv @ g, [-1.0]]))  # (CLF) L_gV u - delta <= -L_fV - alpha
        h_u.append(-gv @ f - qp.alpha.value(qp.clf.value(x)))
    for i, h in enumerate(qp.cbfs):
        gh = h.grad(x)
        row = -(gh @ g)  # (CBF) -L_gh u <= L_fh + beta(h)
        rows.append(np.concatenate([row, [0.0]]) if has_clf else row)
        h_u.append(gh @ f + qp.beta(i).value(h.value(x)))
    res = solve_qp(P, c, np.array(rows), np.array(h_u)) if rows else solve_qp(P, c)
    N = len(qp.cbfs)
    if res.x is None:
        return QPSolution(res.status, None, 0.0, 0.0, np.zeros(N), np.zeros(N, bool), False)
    u = res.x[:m]
    delta = float(res.x[m]) if has_clf else 0.0
    slack = np.array(h_u) - np.array(rows) @ res.x
    k0 = int(has_clf)
    scale = 1.0 + np.abs(np.array(h_u))
    active = slack[k0:] <= ACTIVE_TOL * scale[k0:]
    clf_active = bool(has_clf and slack[0] <= ACTIVE_TOL * scale[0])
    lam0 = qp.p * delta if has_clf else 0.0  # (5.16)
    lam = np.zeros(N)
    if active.any():
        # (5.15): H (u - u_nom) + lam0 L_gV' = sum_i lam_i L_gh_i'
        rhs = H @ (u - u_nom) + (lam0 * (g.T @ qp.clf.grad(x)) if has_clf else 0.0)
        idx = np.flatnonzero(active)
        Lg = np.array([g.T @ qp.cbfs[i].grad(x) for i in idx]).T
        lam[idx] = nnls(Lg, rhs)[0]
    return QPSolution(res.status, u, delta, lam0, lam, active, clf_active)


def closed_loop(qp: GeneralisedQP, x: np.ndarray) -> np.ndarray:
    """f_cl(x) = f(x) + g(x) u*(x) (5.17); NaN where the QP has no solution."""
    sol = solve_generalised_qp(qp, x)
    if sol.u is None:
        return np.full(x.size, np.nan)
    return qp.system.f(x) + qp.system.g(x) @ sol.u


def is_feasible(qp: GeneralisedQP, x: np.ndarray) -> bool:
    """Theorem 5.1.1 at one state: the CBF rows {u : L_g h_i u >= -L_f h_i - beta_i(h_i)} have a
    common solution (the slacked CLF never makes (5.1) infeasible). Checked as a feasibility QP
    min |u|^2 over those rows; its dual is condition (5.2)."""
    x = np.asarray(x, float)
    g, f = qp.system.g(x), qp.system.f(x)
    m = g.shape[1]
    if not qp.cbfs:
        return True
    rows = np.array([-(h.grad(x) @ g) for h in qp.cbfs])
    h_u = np.array([h.grad(x) @ f + qp.beta(i).value(h.value(x)) for i, h in enumerate(qp.cbfs)])
    return solve_qp(2.0 * np.eye(m), np.zeros(m), rows, h_u).status == "solved"
