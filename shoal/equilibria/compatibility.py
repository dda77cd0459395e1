"""CLF compatibility (sec. 5.3.4): the test of Cor. 5.3.1.1, the sufficient barrier of Lemma
5.3.2 and the compatible Hessian of (5.130).

    H_Vi = argmin_{H > 0} |H - H_Vr|_F^2  s.t.  H A + A' H <= 0 (LTI only),
                                                B(q) >= 0,  S'(lambda) >= 0           (5.130)
    B(q) = min_{lambda in I, lambda >= 0} n(lambda) - eps |P(lambda)|^2,  I = (-inf, sigma]
           the first NSD interval of S (5.129); here in the normalised form q - eps.
The NLP is solved with scipy's SLSQP over the Cholesky factor of H (H stays PD).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.polynomial.polynomial as npoly
from scipy.optimize import minimize

from shoal.equilibria.pencil import Pencil, analyse_pencil, nsd_intervals
from shoal.equilibria.problem import QuadraticProblem

SAFE_TOL = 1.8  # eps > 1 of Lemma 5.3.2 (the reference implementation's safe_tol)


def is_compatible(problem: QuadraticProblem, i: int, H: np.ndarray | None = None
                  ) -> bool | None:
    """Cor. 5.3.1.1: i-th compatible iff no root lambda_e >= 0 of z has S(lambda_e) NSD;
    None (unknown) when a candidate root was dropped (then never taken as compatible)."""
    prob = problem if H is None else problem.with_clf_hessian(H)
    return analyse_pencil(prob.pencil(i)).compatible


def barrier_margin(pen: Pencil, eps: float = SAFE_TOL, samples: int = 400) -> float:
    """(5.129) min over I cap [0, inf) of q(lambda) - eps (+inf if I has no lambda >= 0)."""
    nsd = nsd_intervals(pen, samples=samples)
    if not nsd or nsd[0][0] != -np.inf or nsd[0][1] < 0:
        return np.inf
    sigma = min(nsd[0][1], 1e7)
    lams = np.concatenate([np.linspace(0.0, sigma, samples), [sigma]])
    qs = np.array([_q(pen, x) for x in lams])
    return float(np.nanmin(qs) - eps)


def _q(pen: Pencil, lam: float) -> float:
    try:
        return pen.q(lam)
    except np.linalg.LinAlgError:
        return np.nan


def s_polynomial_2d(pen: Pencil) -> np.ndarray:
    """n = 2: S(lambda) = r' (P + P') r with the polynomial basis r = J H_h adjP w of
    (H_h adjP w)^perp (Lemma 5.3.1 (iv)); a cubic, returned as ascending coefficients."""
    J = np.array([[0.0, -1.0], [1.0, 0.0]])
    lams = np.linspace(-1.0, 1.0, 4) * (1.0 + np.linalg.norm(pen.N))
    vals = []
    for x in lams:
        P = x * pen.M - pen.N
        adj = np.array([[P[1, 1], -P[0, 1]], [-P[1, 0], P[0, 0]]])
        r = J @ pen.H_h @ adj @ pen.w
        vals.append(r @ (P + P.T) @ r)
    return npoly.polyfit(lams, vals, 3)


def monotonicity_margin(pen: Pencil) -> float:
    """S' = D0 + D1 l + D2 l^2 >= 0 for all l  <=>  lambda_min([[D0, D1/2], [D1/2, D2]]) >= 0
    (coefficients normalised by their mean magnitude). Only defined for n = 2 (S scalar)."""
    d = npoly.polyder(s_polynomial_2d(pen))
    d = np.pad(d, (0, 3 - d.size))
    d = d / max(np.mean(np.abs(d)), 1e-300)
    return float(np.min(np.linalg.eigvalsh(np.array([[d[0], d[1] / 2], [d[1] / 2, d[2]]]))))


@dataclass(frozen=True)
class CompatibleHessian:
    H: np.ndarray
    compatible: bool  # Cor. 5.3.1.1 says compatible for H (an unknown verdict is not)
    changed: bool  # False when the reference was already compatible
    clf_margin: float  # -lambda_max(H A + A' H) (>= 0 required; inf for driftless)
    barrier_margin: float  # (5.129) min q - eps on I cap [0, inf)
    monotonicity_margin: float  # n = 2 only (nan otherwise)


def _margins(problem: QuadraticProblem, i: int, H: np.ndarray, eps: float
             ) -> tuple[float, float, float]:
    prob = problem.with_clf_hessian(H)
    pen = prob.pencil(i)
    clf = (np.inf if problem.kind != "lti"
           else -float(np.max(np.linalg.eigvalsh(H @ problem.A + problem.A.T @ H))))
    mono = monotonicity_margin(pen) if problem.n == 2 else np.nan
    return clf, barrier_margin(pen, eps), mono


def compatible_hessian(problem: QuadraticProblem, i: int, eps: float = SAFE_TOL
                       ) -> CompatibleHessian:
    """(5.130) for CBF i; returns H_Vr itself when it is already i-th compatible."""
    H_r = problem.clf_hessian
    if is_compatible(problem, i) is True:
        return CompatibleHessian(H_r, True, False, *_margins(problem, i, H_r, eps))
    n = problem.n
    tril = np.tril_indices(n)
    scale = np.linalg.norm(H_r)

    def hess(theta: np.ndarray) -> np.ndarray:
        L = np.zeros((n, n))
        L[tril] = theta
        return L @ L.T

    def cost(theta: np.ndarray) -> float:
        return float(np.sum((hess(theta) - H_r) ** 2)) / scale**2

    def constraints(theta: np.ndarray) -> np.ndarray:
        clf, bar, mono = _margins(problem, i, hess(theta), eps)
        out = [min(bar, 10.0)]
        if problem.kind == "lti":
            out.append(clf / scale)
        if n == 2:
            out.append(mono)
        return np.array(out)

    theta0 = np.linalg.cholesky(H_r)[tril]
    best = None
    for start in (theta0, theta0 * np.linspace(0.6, 1.4, theta0.size)):
        res = minimize(cost, start, method="SLSQP",
                       constraints=[{"type": "ineq", "fun": constraints}],
                       options={"maxiter": 200, "ftol": 1e-9})
        H = hess(res.x)
        H = 0.5 * (H + H.T)
        if np.all(constraints(res.x) >= -1e-6) and is_compatible(problem, i, H) is True:
            if best is None or cost(res.x) < cost(best):
                best = res.x
    if best is None:
        H = hess(theta0)
        return CompatibleHessian(H, False, False, *_margins(problem, i, H, eps))
    H = hess(best)
    H = 0.5 * (H + H.T)
    return CompatibleHessian(H, True, True, *_margins(problem, i, H, eps))
