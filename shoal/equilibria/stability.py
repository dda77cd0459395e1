"""Closed-loop Jacobians and stability verdicts at equilibria (sec. 5.1.2).

Exact test: the Jacobian of the QP closed loop for a fixed active set {CLF} u A. It is obtained
by the implicit-function theorem on the active KKT rows (5.37) - the same matrix as (5.35),
(5.50) and (5.56), without their case distinctions - and checked in the tests against finite
differences of the real QP closed loop.
Thesis tests: Thm 5.1.4 (interior), Thm 5.1.5 (n active CBFs), Thm 5.1.6 / (5.73) (boundary),
Cor. 5.1.6.1 / (5.98) (driftless). Both verdicts are reported; `agree` flags a disagreement.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import null_space

from shoal.equilibria.generalised_qp import GeneralisedQP

STABILITY_TOL = 1e-9


@dataclass(frozen=True)
class Verdict:
    stable_thesis: bool
    stable_exact: bool
    eigenvalues: np.ndarray  # of the exact closed-loop Jacobian

    @property
    def agree(self) -> bool:
        return self.stable_thesis == self.stable_exact


def _dGv(qp: GeneralisedQP, x: np.ndarray, v: np.ndarray, dv: np.ndarray) -> np.ndarray:
    """d(G(x) v(x))/dx = G dv/dx + [dG/dx_k v]_k (below (5.4))."""
    G = qp.G(x)
    out = G @ dv
    gj = qp.system.g_jac
    if gj is not None:
        g = qp.system.g(x)
        Hinv = np.linalg.inv(qp.weight(g.shape[1]))
        dg = gj(x)  # (n, m, n)
        for k in range(x.size):
            dG = dg[:, :, k] @ Hinv @ g.T + g @ Hinv @ dg[:, :, k].T
            out[:, k] += dG @ v
    return out


def fa_jacobian(qp: GeneralisedQP, x: np.ndarray, idx: list[int], lam: np.ndarray) -> np.ndarray:
    """(5.4)/(5.105) J_fa = df_nom/dx - p d(G alpha(V) grad V)/dx + sum lam_i d(G grad h_i)/dx."""
    J = qp.f_nom_jac(x)
    force, dforce = qp.clf_force(x)
    J = J - qp.p * _dGv(qp, x, force, dforce)
    for i, li in zip(idx, lam, strict=True):
        h = qp.cbfs[i]
        J = J + li * _dGv(qp, x, h.grad(x), h.hess(x))
    return J


def closed_loop_jacobian(qp: GeneralisedQP, x: np.ndarray, idx: list[int], lam: np.ndarray,
                         lam0: float) -> np.ndarray:
    """Exact Jacobian of f_cl = f_nom + G(-lam0 grad V + sum lam_i grad h_i) (5.17), where the
    multipliers follow x through the active rows  Phi_0 = grad V' f_cl + alpha(V) - lam0/p = 0,
    Phi_i = grad h_i' f_cl + beta_i(h_i) = 0  (the KKT system (5.37))."""
    n = x.size
    G = qp.G(x)
    has_clf = qp.clf is not None
    grads, hessians = [], []
    if has_clf:
        grads.append(-qp.clf.grad(x))
        hessians.append(-qp.clf.hess(x))
    for i in idx:
        grads.append(qp.cbfs[i].grad(x))
        hessians.append(qp.cbfs[i].hess(x))
    mult = np.concatenate([[lam0] if has_clf else [], lam])
    U = np.array(grads).T.reshape(n, len(grads))  # U_bar = [-grad V, grad h_A]
    v = U @ mult
    dv = sum((mk * Hk for mk, Hk in zip(mult, hessians, strict=True)), np.zeros((n, n)))
    Jx = qp.f_nom_jac(x) + _dGv(qp, x, v, dv)
    fcl = qp.f_nom(x) + G @ v
    rows_x, rows_l = [], []
    k = 0
    if has_clf:
        gv, hv, V = qp.clf.grad(x), qp.clf.hess(x), qp.clf.value(x)
        rows_x.append(fcl @ hv + gv @ Jx + qp.alpha.deriv(V) * gv)
        e0 = np.zeros(len(mult))
        e0[0] = 1.0 / qp.p
        rows_l.append(gv @ G @ U - e0)
        k = 1
    for i in idx:
        h = qp.cbfs[i]
        gh = h.grad(x)
        rows_x.append(fcl @ h.hess(x) + gh @ Jx + qp.beta(i).deriv(h.value(x)) * gh)
        rows_l.append(gh @ G @ U)
    del k
    if not rows_x:
        return Jx
    dmult = -np.linalg.solve(np.array(rows_l), np.array(rows_x))
    return Jx + G @ U @ dmult


def _hurwitz(eig: np.ndarray, scale: float) -> bool:
    return bool(np.max(eig.real) < -STABILITY_TOL * scale)


def boundary_verdict(qp: GeneralisedQP, x: np.ndarray, idx: list[int], lam: np.ndarray
                     ) -> Verdict:
    """Stability of a boundary equilibrium with active CBFs idx and multipliers lam."""
    n = x.size
    V = qp.clf.value(x) if qp.clf is not None else 0.0
    lam0 = qp.p * qp.alpha.value(V) if qp.clf is not None else 0.0  # Thm 5.1.2
    Jcl = closed_loop_jacobian(qp, x, idx, lam, lam0)
    eig = np.linalg.eigvals(Jcl)
    scale = 1.0 + np.max(np.abs(eig))
    U = np.array([qp.cbfs[i].grad(x) for i in idx]).T.reshape(n, len(idx))
    W = null_space(U.T)
    if W.shape[1] == 0:
        thesis = True  # Thm 5.1.5: r = n active CBFs
    else:
        if qp.system.driftless:
            # (5.98): v' (sum lam_i H_hi - p d(alpha grad V)/dx) v > 0 => unstable
            K = -qp.p * qp.clf_force(x)[1]
            for i, li in zip(idx, lam, strict=True):
                K = K + li * qp.cbfs[i].hess(x)
        else:
            K = fa_jacobian(qp, x, idx, lam)  # (5.73)
        M = 0.5 * W.T @ (K + K.T) @ W
        thesis = bool(np.max(np.linalg.eigvalsh(M)) <= STABILITY_TOL * (1 + np.abs(M).max()))
    # exact: remaining n - r eigenvalues on span{grad h}^perp (Thm 5.1.5 takes the others)
    exact_eig = np.linalg.eigvals(W.T @ Jcl @ W) if W.shape[1] else np.array([-1.0])
    return Verdict(thesis, _hurwitz(exact_eig, scale), eig)


def interior_verdict(qp: GeneralisedQP, x: np.ndarray) -> Verdict:
    """Thm 5.1.4 (J_fa(x, 0) Hurwitz) and the exact (5.26)/(5.70) J_fcl = P_V J_fa."""
    Jfa = fa_jacobian(qp, x, [], np.zeros(0))
    eig_fa = np.linalg.eigvals(Jfa)
    scale = 1.0 + np.max(np.abs(eig_fa))
    thesis = _hurwitz(eig_fa, scale)
    force, _ = qp.clf_force(x)
    if qp.clf is not None and np.linalg.norm(force) < 1e-12 and _gradient_singular(qp, x):
        exact, eig = _center_verdict(qp, x), eig_fa
        return Verdict(thesis, exact, eig)
    G = qp.G(x)
    gv = qp.clf.grad(x) if qp.clf is not None else np.zeros(x.size)
    c = 1.0 / qp.p + gv @ G @ gv
    P_V = np.eye(x.size) - np.outer(G @ gv, gv) / c  # (5.26)
    eig = np.linalg.eigvals(P_V @ Jfa)  # (5.70)
    return Verdict(thesis, _hurwitz(eig, scale), eig)


def _gradient_singular(qp: GeneralisedQP, x: np.ndarray) -> bool:
    with np.errstate(all="ignore"):
        return not np.all(np.isfinite(qp.clf.grad(x)))


def _center_verdict(qp: GeneralisedQP, x: np.ndarray, radius: float = 1e-4) -> bool:
    """At the centre of the transformed CLF V = sqrt(2 calV/alpha) grad V is undefined and the
    closed loop is positively homogeneous of degree 1 nearby, so the sign of V_dot on a small
    sphere decides: V_dot < 0 in every sampled direction means V is a strict Lyapunov function
    (sufficient; a Jacobian does not exist there)."""
    from shoal.equilibria.generalised_qp import closed_loop

    n = x.size
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(64 * n, n))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    for d in dirs:
        y = x + radius * d
        if qp.clf.grad(y) @ closed_loop(qp, y) >= 0.0:
            return False
    return True
