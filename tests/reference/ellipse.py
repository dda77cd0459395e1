"""Ellipses as quadratic barriers, and the exact vehicle-pair barrier (thesis 4.1-4.2).

An ellipse is (p_i, H_i) with h_i(p) = 1/2 (p - p_i)' H_i (p - p_i) - 1/2   (4.3), so h < 0 inside,
h = 0 on the boundary. H = R(psi) diag(1/a^2, 1/b^2) R(psi)'  (4.8), a along the body x axis.

The pair barrier h_ij = min_rho h_i(E_j(rho)) (4.11) is a degree-2 trigonometric polynomial in
rho; its stationary points are the unit-circle roots of a quartic in z = exp(i rho), so all
candidates are found at once (`trig_quadratic_min`) and the minimum over them is global.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from .pf import rot

S = np.array([[0.0, -1.0], [1.0, 0.0]])  # dR/dphi = R S = S R (sec. 0)


def ellipse_matrix(angle: float, axes: np.ndarray) -> np.ndarray:
    """H = R(angle) diag(1/a^2, 1/b^2) R(angle)'  (4.8)."""
    r = rot(angle)
    return r @ np.diag([1.0 / axes[0] ** 2, 1.0 / axes[1] ** 2]) @ r.T


@dataclass(frozen=True)
class Ellipse:
    """Ellipse with centre `center`, semi-axes `axes` = [a, b] and orientation `angle` of a."""

    center: np.ndarray
    axes: np.ndarray
    angle: float

    @staticmethod
    def make(center: np.ndarray, axes: np.ndarray, angle: float) -> Ellipse:
        axes = np.asarray(axes, float)
        if axes.shape != (2,) or not np.all(axes > 0) or not np.all(np.isfinite(axes)):
            raise ValueError(f"ellipse axes must be two positive numbers, got {axes!r}")
        return Ellipse(np.asarray(center, float)[:2].copy(), axes, float(angle))

    @property
    def H(self) -> np.ndarray:
        return ellipse_matrix(self.angle, self.axes)

    def barrier(self, p: np.ndarray) -> float:
        """h_i(p) = 1/2 (p - p_i)' H_i (p - p_i) - 1/2  (4.3)."""
        d = np.asarray(p, float) - self.center
        return float(0.5 * d @ self.H @ d - 0.5)

    def gradient(self, p: np.ndarray) -> np.ndarray:
        """grad h_i(p) = H_i (p - p_i)  (4.4)."""
        return self.H @ (np.asarray(p, float) - self.center)

    def boundary(self, rho: np.ndarray | float) -> np.ndarray:
        """E(rho) = p + R(angle) [a cos rho, b sin rho]  (4.12); shape (..., 2)."""
        rho = np.asarray(rho, float)
        local = np.stack([self.axes[0] * np.cos(rho), self.axes[1] * np.sin(rho)], axis=-1)
        return self.center + local @ rot(self.angle).T

    def scaled(self, factor: float) -> Ellipse:
        return Ellipse(self.center, self.axes * factor, self.angle)

    def support(self, n: np.ndarray) -> np.ndarray:
        """Support function max_{x in E} n.x for unit directions n of shape (..., 2)."""
        local = n @ rot(self.angle)  # n expressed in the ellipse frame
        return n @ self.center + np.hypot(self.axes[0] * local[..., 0],
                                          self.axes[1] * local[..., 1])


def check_body_axes(axes: np.ndarray) -> np.ndarray:
    """A vehicle body ellipse must not be a circle: (4.10) would vanish and the barrier would
    give no steering authority (remark after 4.10). Raises ValueError otherwise."""
    axes = np.asarray(axes, float)
    if axes.shape != (2,) or not np.all(axes > 0):
        raise ValueError(f"body axes must be [a, b] with a, b > 0, got {axes.tolist()}")
    if abs(axes[0] - axes[1]) < 1e-6 * max(axes):
        raise ValueError(f"body axes {axes.tolist()} are equal: a circular body loses steering "
                         "authority in the barrier (dh/dphi = 0, remark after 4.10); use a != b")
    return axes


def fit_to_box(corners: np.ndarray, ratio: float) -> Ellipse:
    """Ellipse through the 4 corners of a bounding box with fixed ratio b/a (remark, Fig. 4.2).

    a = sqrt(l^2 + (w/k)^2), b = k a, oriented along the longer side; the rectangle lies in h <= 0.
    """
    c = np.asarray(corners, float)
    if c.shape != (4, 2) or not np.all(np.isfinite(c)):
        raise ValueError("corners must be a 4x2 array of finite numbers")
    if not 0 < ratio <= 1:
        raise ValueError(f"axis ratio must be in (0, 1], got {ratio}")
    center = c.mean(axis=0)
    sides = c[1:] - c[0]  # in any corner order: two sides and the diagonal (the longest)
    lengths = np.linalg.norm(sides, axis=1)
    order = np.argsort(lengths)
    longest = sides[order[1]]  # the longer side
    angle = float(np.arctan2(longest[1], longest[0]))
    local = (c - center) @ rot(angle)
    half_l, half_w = np.max(np.abs(local), axis=0)
    a = float(np.sqrt(half_l**2 + (half_w / ratio) ** 2))
    return Ellipse.make(center, [a, ratio * a], angle)


def box_corners(center: np.ndarray, length: float, width: float, heading: float) -> np.ndarray:
    """The four corners (counter-clockwise) of a length x width rectangle."""
    half = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * [length / 2, width / 2]
    return np.asarray(center, float)[:2] + half @ rot(heading).T


def trig_quadratic_min(K: np.ndarray, k: np.ndarray, k0: float) -> tuple[float, float]:
    """Global min over rho of f = 1/2 s'Ks + k's + k0 with s = [cos rho, sin rho].

    Hand-written because no library minimises a trigonometric polynomial globally: f' is
    A sin 2rho + B cos 2rho + C cos rho + D sin rho, and z^2 f'(rho), z = exp(i rho), is a quartic
    whose roots contain every stationary point. Every root's angle is a candidate (a spurious
    candidate only gives a larger f), plus a few fixed angles; the best is Newton-polished.
    Returns (f_min, rho_min).
    """
    A, B = 0.5 * (K[1, 1] - K[0, 0]), K[0, 1]
    C, D = k[1], -k[0]
    coeffs = np.array([A / 2j + B / 2, C / 2 + D / 2j, 0.0, C / 2 - D / 2j, -A / 2j + B / 2])
    scale = np.max(np.abs(coeffs))
    cands = [0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi]
    if scale > 1e-300:
        c = coeffs / scale
        nz = np.flatnonzero(np.abs(c) > 1e-13)
        if nz.size and nz[0] < 4:
            cands.extend(np.angle(np.roots(c[nz[0]:])))
    rho = np.asarray(cands, float)

    def f(r: np.ndarray) -> np.ndarray:
        s = np.stack([np.cos(r), np.sin(r)])
        return 0.5 * np.einsum("i...,ij,j...->...", s, K, s) + k @ s + k0

    r = float(rho[np.argmin(f(rho))])
    for _ in range(3):  # Newton on f'(rho) = 0 around the global candidate
        d1 = A * np.sin(2 * r) + B * np.cos(2 * r) + C * np.cos(r) + D * np.sin(r)
        d2 = 2 * A * np.cos(2 * r) - 2 * B * np.sin(2 * r) - C * np.sin(r) + D * np.cos(r)
        if d2 <= 1e-12:
            break
        step = d1 / d2
        if abs(step) > 0.1:
            break
        r_new = r - step
        if f(np.array([r_new]))[0] > f(np.array([r]))[0]:
            break
        r = r_new
    return float(f(np.array([r]))[0]), r


def dh_dphi(delta: np.ndarray, angle: float, axes: np.ndarray) -> float:
    """dh_i/dphi_i = 1/2 (1/a^2 - 1/b^2) delta' R [[0,1],[1,0]] R' delta   (4.10)."""
    r = rot(angle)
    swap = np.array([[0.0, 1.0], [1.0, 0.0]])
    return float(0.5 * (1 / axes[0] ** 2 - 1 / axes[1] ** 2) * delta @ r @ swap @ r.T @ delta)


@dataclass(frozen=True)
class PairBarrier:
    """h_ij (4.11) with its partial derivatives (4.15)-(4.16) at the minimiser rho*."""

    h: float
    rho: float
    dh_dpi: np.ndarray
    dh_dphii: float
    dh_dpj: np.ndarray
    dh_dphij: float

    def rate(self, pose_i: np.ndarray, u_i: np.ndarray, pose_j: np.ndarray,
             u_j: np.ndarray) -> float:
        """h_ij dot (4.17) for unicycle inputs u = [v_f, omega]."""
        return float(self.dh_dpi @ [np.cos(pose_i[2]), np.sin(pose_i[2])] * u_i[0]
                     + self.dh_dphii * u_i[1]
                     + self.dh_dpj @ [np.cos(pose_j[2]), np.sin(pose_j[2])] * u_j[0]
                     + self.dh_dphij * u_j[1])


def pair_barrier(pose_i: np.ndarray, axes_i: np.ndarray, pose_j: np.ndarray,
                 axes_j: np.ndarray) -> PairBarrier:
    """h_ij = min_rho h_i(E_j(rho)) (4.11), ellipses centred at the poses' [x, y]."""
    axes_i, axes_j = np.asarray(axes_i, float), np.asarray(axes_j, float)
    H = ellipse_matrix(pose_i[2], axes_i)
    A = rot(pose_j[2]) @ np.diag(axes_j)  # E_j(rho) - p_i = c + A s
    c = np.asarray(pose_j[:2], float) - np.asarray(pose_i[:2], float)
    h, rho = trig_quadratic_min(A.T @ H @ A, A.T @ H @ c, 0.5 * c @ H @ c - 0.5)
    local = np.array([axes_j[0] * np.cos(rho), axes_j[1] * np.sin(rho)])
    delta = c + rot(pose_j[2]) @ local  # delta_i* = E_j(rho*) - p_i
    g = H @ delta
    dE_dphij = rot(pose_j[2]) @ S @ local  # (4.14)
    return PairBarrier(h=h, rho=rho, dh_dpi=-g, dh_dphii=dh_dphi(delta, pose_i[2], axes_i),
                       dh_dpj=g, dh_dphij=float(dE_dphij @ g))  # (4.15)-(4.16)


def overlap(e1: Ellipse, e2: Ellipse) -> bool:
    """Exact interior-overlap test: e2's boundary enters e1 (h_12 < 0, 4.11) or e1 lies inside
    e2 (then e1's centre is inside e2)."""
    h12 = pair_barrier(np.r_[e1.center, e1.angle], e1.axes, np.r_[e2.center, e2.angle], e2.axes).h
    return h12 < 0 or e2.barrier(e1.center) < 0


def clearance(e1: Ellipse, e2: Ellipse, samples: int = 72) -> float:
    """Signed distance between two ellipses (m): the gap if disjoint, minus the penetration
    depth (minimum translation distance) if they overlap.

    Separating-axis identity for convex sets: max over unit n of [min_{y in e2} n.y -
    max_{x in e1} n.x]. Support functions are closed form; the 1-D maximum over the direction
    angle is bracketed by sampling and refined with scipy's bounded scalar minimiser.
    """
    d = e2.center - e1.center

    def gap(theta: np.ndarray) -> np.ndarray:
        n = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
        return n @ d - (e1.support(n) - n @ e1.center) - (e2.support(-n) + n @ e2.center)

    theta = np.linspace(-np.pi, np.pi, samples, endpoint=False)
    g = gap(theta)
    best = float(theta[np.argmax(g)])
    step = 2 * np.pi / samples
    res = minimize_scalar(lambda t: -float(gap(np.array(t))), bounds=(best - step, best + step),
                          method="bounded", options={"xatol": 1e-10})
    return float(max(-res.fun, g.max()))


def point_distance(e: Ellipse, q: np.ndarray) -> float:
    """Euclidean distance (m) from a point outside the ellipse to it (0 inside).

    ||q - E(rho)||^2 is again a degree-2 trigonometric polynomial: `trig_quadratic_min`.
    """
    q = np.asarray(q, float)
    if e.barrier(q) <= 0:
        return 0.0
    A = rot(e.angle) @ np.diag(e.axes)
    c = e.center - q  # E(rho) - q = c + A s
    val, _ = trig_quadratic_min(2 * A.T @ A, 2 * A.T @ c, float(c @ c))  # f = ||c + A s||^2
    return float(np.sqrt(max(val, 0.0)))
