"""Quadratic CLF/CBF on LTI or driftless full-rank systems (sec. 5.3): the matrix pencil
P(lambda) = lambda M - N, the Q-function (5.122), the zero polynomial z = n - |P|^2 and the
stability matrix S(lambda) (5.124).

LTI (5.117):       M = B B' H_h,  N = p B B' H_V - A,  w = N (x_i - x0)
driftless (5.118): M = H_h,       N = p H_V,           w = N (x_i - x0)
A root lambda_e >= 0 of z outside the pencil spectrum gives the boundary equilibrium
x_e = P(lambda_e)^-1 w + x_i; it is stable iff S(lambda_e) is negative semidefinite (Lemma
5.3.1 (iv)), S = R' (P + P') R with R an orthonormal basis of (H_h nu)^perp (the sign pattern
does not depend on the basis: congruence).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.polynomial.polynomial as npoly
from scipy.linalg import eigvals, null_space
from scipy.optimize import brentq

ROOT_IMAG_TOL = 1e-6
ROOT_MAX = 1e7
TRIM_RTOL = 1e-10


@dataclass(frozen=True)
class Pencil:
    M: np.ndarray
    N: np.ndarray
    w: np.ndarray
    H_h: np.ndarray
    x_i: np.ndarray
    x0: np.ndarray

    def P(self, lam: float) -> np.ndarray:
        return lam * self.M - self.N

    def nu(self, lam: float) -> np.ndarray:
        """(5.121) nu = P^-1 w = x - x_i."""
        return np.linalg.solve(self.P(lam), self.w)

    def q(self, lam: float) -> float:
        """(5.122) q = nu' H_h nu."""
        v = self.nu(lam)
        return float(v @ self.H_h @ v)


def lti_pencil(A, B, H_V, x0, H_h, x_i, p: float) -> Pencil:
    BB = B @ B.T
    N = p * BB @ H_V - A
    return Pencil(BB @ H_h, N, N @ (x_i - x0), H_h, x_i, x0)


def driftless_pencil(H_V, x0, H_h, x_i, p: float) -> Pencil:
    N = p * H_V
    return Pencil(np.array(H_h, float), N, N @ (x_i - x0), H_h, x_i, x0)


def _trim(c: np.ndarray, radius: float) -> np.ndarray:
    """Drop near-zero leading coefficients (singular M: no spurious roots near 1e16)."""
    c = np.array(c, float)
    mags = np.abs(c) * radius ** np.arange(c.size)
    top = mags.max() if mags.size else 0.0
    while c.size > 1 and mags[-1] <= TRIM_RTOL * top:
        c, mags = c[:-1], mags[:-1]
    return c


@dataclass(frozen=True)
class Polynomials:
    det: np.ndarray  # |P(lambda)|, ascending coefficients
    adj_w: np.ndarray  # adjP(lambda) w, shape (deg+1, n)
    numer: np.ndarray  # n(lambda) (5.123)
    zero: np.ndarray  # z(lambda) = n - |P|^2


def polynomials(pen: Pencil) -> Polynomials:
    n = pen.w.size
    radius = max(1.0, np.linalg.norm(pen.N, 2) / max(np.linalg.norm(pen.M, 2), 1e-300))
    pts = radius * np.exp(2j * np.pi * (np.arange(n + 1) + 0.25) / (n + 1))
    dets = np.array([np.linalg.det(pen.P(s)) for s in pts])
    adjs = np.array([d * np.linalg.solve(pen.P(s), pen.w.astype(complex))
                     for s, d in zip(pts, dets, strict=True)])
    # shift back: values were sampled at radius * exp(i(2 pi k + pi/2)/(n+1))
    rot = np.exp(2j * np.pi * 0.25 / (n + 1)) ** np.arange(n + 1)
    det_c = _trim(_dft(dets, radius, rot), radius)
    adj_c = _dft(adjs, radius, rot)
    adj_rows = [_trim(adj_c[:, j], radius) for j in range(n)]
    deg = max(r.size for r in adj_rows)
    adj = np.zeros((deg, n))
    for j, r in enumerate(adj_rows):
        adj[: r.size, j] = r
    numer = np.zeros(1)
    for a in range(n):
        for b in range(n):
            if pen.H_h[a, b] != 0.0:
                numer = npoly.polyadd(numer, pen.H_h[a, b] * npoly.polymul(adj[:, a], adj[:, b]))
    zero = _trim(npoly.polysub(numer, npoly.polymul(det_c, det_c)), radius)
    return Polynomials(det_c, adj, _trim(numer, radius), zero)


def _dft(values: np.ndarray, radius: float, rot: np.ndarray) -> np.ndarray:
    """Coefficients (ascending) of a polynomial from its values at radius * rot * roots of
    unity. Hand-written because numpy has no matrix-polynomial interpolation; the DFT on a
    circle is exact for degree < len(values) and well conditioned (tested against np.poly)."""
    shape = (-1,) + (1,) * (values.ndim - 1)
    coef = np.fft.fft(values, axis=0) / values.shape[0]
    k = np.arange(values.shape[0]).reshape(shape)
    return (coef / (radius ** k) / rot.reshape(shape)).real


def pencil_eigenvalues(pen: Pencil) -> np.ndarray:
    """The finite part of the pencil spectrum sigma_P (det(lambda M - N) = 0)."""
    ev = eigvals(pen.N, pen.M)
    return ev[np.isfinite(ev)]


def real_roots(coef: np.ndarray, lo: float = 0.0, hi: float = ROOT_MAX) -> np.ndarray:
    """Real roots in [lo, hi), polished by Newton steps."""
    if coef.size < 2:
        return np.zeros(0)
    r = npoly.polyroots(coef)
    keep = r[np.abs(r.imag) <= ROOT_IMAG_TOL * np.maximum(1.0, np.abs(r.real))].real
    d = npoly.polyder(coef)
    out = []
    for x in keep:
        for _ in range(5):
            dv = npoly.polyval(x, d)
            if dv == 0:
                break
            x = x - npoly.polyval(x, coef) / dv
        if lo - 1e-9 <= x < hi:
            out.append(max(x, lo))
    out.sort()
    uniq: list[float] = []
    for x in out:
        if not uniq or abs(x - uniq[-1]) > 1e-7 * max(1.0, abs(x)):
            uniq.append(x)
    return np.array(uniq)


def s_matrix(pen: Pencil, lam: float, nu: np.ndarray | None = None) -> np.ndarray:
    """(5.124) S(lambda) = R' (P + P') R, R an orthonormal basis of (H_h nu(lambda))^perp."""
    P = pen.P(lam)
    grad_h = pen.H_h @ (np.linalg.solve(P, pen.w) if nu is None else nu)
    R = null_space(grad_h.reshape(1, -1))
    return R.T @ (P + P.T) @ R


def s_max_eig(pen: Pencil, lam: float) -> float:
    try:
        return float(np.max(np.linalg.eigvalsh(s_matrix(pen, lam))))
    except np.linalg.LinAlgError:
        return np.nan


def nsd_intervals(pen: Pencil, samples: int = 4001) -> list[tuple[float, float]]:
    """Intervals of lambda where S(lambda) is negative semidefinite, found on a tan-spaced grid
    over the whole real line and refined with brentq on lambda_max(S)."""
    scale = max(1.0, np.linalg.norm(pen.N, 2) / max(np.linalg.norm(pen.M, 2), 1e-300))
    t = np.linspace(-np.pi / 2, np.pi / 2, samples)[1:-1]
    lams = scale * np.tan(t)
    vals = np.array([s_max_eig(pen, x) for x in lams])
    ok = np.isfinite(vals)
    lams, vals = lams[ok], vals[ok]
    tol = 1e-12 * scale
    neg = vals <= tol
    f = lambda x: s_max_eig(pen, x) - tol
    intervals: list[tuple[float, float]] = []
    start = -np.inf if neg[0] else None
    for k in range(1, lams.size):
        if neg[k] == neg[k - 1]:
            continue
        edge = brentq(f, lams[k - 1], lams[k], xtol=1e-10 * scale) if np.isfinite(
            f(lams[k - 1]) * f(lams[k])) else 0.5 * (lams[k - 1] + lams[k])
        if neg[k]:
            start = edge
        else:
            intervals.append((start, edge))
            start = None
    if start is not None:
        intervals.append((start, np.inf))
    return intervals


@dataclass(frozen=True)
class PencilEquilibrium:
    lam: float
    x: np.ndarray
    stable: bool  # S(lambda_e) negative semidefinite (Lemma 5.3.1 (iv))
    s_eigenvalues: np.ndarray


@dataclass(frozen=True)
class DroppedRoot:
    """A real root lambda >= 0 of z that was not turned into an equilibrium, and why."""

    lam: float
    reason: str


@dataclass(frozen=True)
class QAnalysis:
    pencil: Pencil
    polys: Polynomials
    eigenvalues: np.ndarray
    q0: float
    equilibria: list[PencilEquilibrium]
    nsd: list[tuple[float, float]]
    continua: list[float]  # pencil eigenvalues with a continuum of boundary equilibria
    dropped: list[DroppedRoot] = field(default_factory=list)

    @property
    def compatible(self) -> bool | None:
        """Cor. 5.3.1.1: False if some root lambda_e >= 0 of z has S(lambda_e) NSD; True if
        none has and every candidate was classified; None (unknown) if a candidate root was
        dropped or a continuum of equilibria was left unclassified."""
        if any(e.stable for e in self.equilibria):
            return False
        if self.dropped or self.continua:
            return None
        return True


def _equilibrium(pen: Pencil, lam: float, nu: np.ndarray) -> PencilEquilibrium:
    s_eig = np.linalg.eigvalsh(s_matrix(pen, lam, nu))
    stable = bool(np.max(s_eig) <= 1e-9 * (1.0 + np.abs(s_eig).max()))
    return PencilEquilibrium(float(lam), nu + pen.x_i, stable, s_eig)


def degenerate_equilibria(pen: Pencil, lam: float) -> tuple[list[PencilEquilibrium], bool]:
    """Pole-zero cancellation: at a pencil eigenvalue with w in the range of P(lam), the
    solutions of P nu = w form nu_p + span(K); those on nu' H_h nu = 1 are equilibria. Returns
    the equilibria and whether they form a continuum (null space of dimension > 1)."""
    P = pen.P(lam)
    K = null_space(P, rcond=1e-9)
    nu_p = np.linalg.lstsq(P, pen.w, rcond=None)[0]
    if K.shape[1] == 0 or np.linalg.norm(P @ nu_p - pen.w) > 1e-8 * (1 + np.linalg.norm(pen.w)):
        return [], False
    if K.shape[1] > 1:
        return [], True
    k = K[:, 0]
    # (nu_p + t k)' H (nu_p + t k) = 1: a t^2 + 2 b t + c = 0
    a, b, c = k @ pen.H_h @ k, k @ pen.H_h @ nu_p, nu_p @ pen.H_h @ nu_p - 1.0
    disc = b * b - a * c
    if disc < 0:
        return [], False
    ts = {(-b + np.sqrt(disc)) / a, (-b - np.sqrt(disc)) / a}
    return [_equilibrium(pen, lam, nu_p + t * k) for t in sorted(ts)], False


def analyse_pencil(pen: Pencil) -> QAnalysis:
    polys = polynomials(pen)
    ev = pencil_eigenvalues(pen)
    eqs: list[PencilEquilibrium] = []
    continua = []
    cancelled = []  # eigenvalues whose pole-zero cancellation was resolved here
    for lam in ev[(np.abs(ev.imag) < 1e-9) & (ev.real >= 0)].real:
        found, continuum = degenerate_equilibria(pen, lam)
        eqs += found
        if continuum:
            continua.append(float(lam))
        if found or continuum:
            cancelled.append(float(lam))
    dropped = []
    for lam in real_roots(polys.zero, hi=np.inf):
        if ev.size and np.min(np.abs(ev - lam)) < 1e-8 * max(1.0, abs(lam)):
            continue  # common root with |P|: pole-zero cancellation, not an equilibrium
        # a cancelled root is at least double (|P|^2 has a double root there), and a double
        # root computed from coefficients with relative error TRIM_RTOL moves by about
        # sqrt(TRIM_RTOL): that close to a resolved cancellation it is that cancellation
        if any(abs(lam - c) < np.sqrt(TRIM_RTOL) * max(1.0, c) for c in cancelled):
            continue
        if lam >= ROOT_MAX:
            dropped.append(DroppedRoot(float(lam), f"lambda beyond the searched range "
                                                   f"[0, {ROOT_MAX:g})"))
            continue
        P = pen.P(lam)
        cond = np.linalg.cond(P)
        if cond > 1e12:
            dropped.append(DroppedRoot(float(lam), f"P(lambda) ill-conditioned "
                                                   f"(cond {cond:.3g} > 1e12)"))
            continue
        nu = np.linalg.solve(P, pen.w)
        q = float(nu @ pen.H_h @ nu)
        if abs(q - 1.0) > 1e-6:
            dropped.append(DroppedRoot(float(lam), f"inaccurate root: q(lambda) = {q:.9g}, "
                                                   "not 1"))
            continue
        eqs.append(_equilibrium(pen, lam, nu))
    eqs.sort(key=lambda e: e.lam)
    d0 = pen.x0 - pen.x_i  # Lemma 5.3.1 (i): nu(0) = x0 - x_i
    q0 = float(d0 @ pen.H_h @ d0)
    return QAnalysis(pen, polys, ev, q0, eqs, nsd_intervals(pen), continua, dropped)
