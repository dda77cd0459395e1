"""Ellipses as quadratic barriers, and the exact vehicle-pair barrier (thesis 4.1-4.2).

An ellipse is (p_i, H_i) with h_i(p) = 1/2 (p - p_i)' H_i (p - p_i) - 1/2   (4.3), so h < 0 inside,
h = 0 on the boundary. H = R(psi) diag(1/a^2, 1/b^2) R(psi)'  (4.8), a along the body x axis.

The pair barrier h_ij = min_rho h_i(E_j(rho)) (4.11) is a degree-2 trigonometric polynomial in
rho; its stationary points are the unit-circle roots of a quartic in z = exp(i rho), so all
candidates are found at once (`trig_quadratic_min`) and the minimum over them is global.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack
from scipy.optimize import minimize_scalar

from shoal.geometry.frames import rot


def ellipse_matrix(angle: float, axes: np.ndarray) -> np.ndarray:
    """H = R(angle) diag(1/a^2, 1/b^2) R(angle)'  (4.8)."""
    r = rot(angle)
    return r @ np.diag([1.0 / axes[0] ** 2, 1.0 / axes[1] ** 2]) @ r.T


def quadratic_form(angle: float, a: float, b: float) -> tuple[float, float, float]:
    """(H11, H12, H22) of H = R(angle) diag(1/a^2, 1/b^2) R(angle)' (4.8), in plain floats
    (the controllers' hot path; `ellipse_matrix` is the same matrix as an array)."""
    c, s = math.cos(angle), math.sin(angle)
    ia, ib = 1.0 / (a * a), 1.0 / (b * b)
    return c * ia * c + s * ib * s, c * ia * s - s * ib * c, s * ia * s + c * ib * c


def dh_dphi_xy(dx: float, dy: float, angle: float, a: float, b: float) -> float:
    """(4.10) for delta = (dx, dy) in plain floats: R [[0,1],[1,0]] R' = [[-sin 2phi, cos 2phi],
    [cos 2phi, sin 2phi]], so delta' R swap R' delta = 2 cos(2 phi) dx dy - sin(2 phi) (dx^2 -
    dy^2)."""
    s2, c2 = math.sin(2.0 * angle), math.cos(2.0 * angle)
    return 0.5 * (1.0 / (a * a) - 1.0 / (b * b)) * (2.0 * c2 * dx * dy - s2 * (dx * dx - dy * dy))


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
    return _trig_min(float(K[0, 0]), float(K[0, 1]), float(K[1, 1]), float(k[0]), float(k[1]),
                     float(k0))


_FIXED = (0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi)
_FIXED_CS = tuple((math.cos(r), math.sin(r)) for r in _FIXED)
_ZCOMPANIONS: dict[int, np.ndarray] = {}


def _zcompanion(n: int) -> np.ndarray:
    """A fresh complex n x n matrix (Fortran order) with ones below the diagonal: the
    companion matrix numpy's `roots` builds, but for its first row."""
    base = _ZCOMPANIONS.get(n)
    if base is None:
        base = _ZCOMPANIONS[n] = np.eye(n, k=-1, dtype=complex, order="F")
    return base.copy(order="F")


def _trig_min(k00: float, k01: float, k11: float, g0: float, g1: float, g: float
              ) -> tuple[float, float]:
    """`trig_quadratic_min` for K = [[k00, k01], [k01, k11]], k = [g0, g1], k0 = g, in plain
    floats but for one eigenvalue call on the quartic's companion matrix (as numpy's `roots`
    builds it)."""
    A, B = 0.5 * (k11 - k00), k01
    C, D = g1, -g0
    # z^2 f' in z = exp(i rho), highest power first: A/2j + B/2, C/2 + D/2j, 0, C/2 - D/2j,
    # -A/2j + B/2
    coeffs = (complex(0.5 * B, -0.5 * A), complex(0.5 * C, -0.5 * D), 0j,
              complex(0.5 * C, 0.5 * D), complex(0.5 * B, 0.5 * A))
    scale = max(abs(coeffs[0]), abs(coeffs[1]), abs(coeffs[3]), abs(coeffs[4]))
    cands = list(_FIXED)
    if scale > 1e-300:
        c = [z / scale for z in coeffs]
        first = next((i for i, z in enumerate(c) if abs(z) > 1e-13), None)
        if first is not None and first < 4:
            p = c[first:]
            while p and p[-1] == 0:  # trailing zeros: roots at z = 0 (angle 0, a candidate)
                p.pop()
            if len(p) > 1:
                n = len(p) - 1
                comp = _zcompanion(n)
                comp[0] = [-z / p[0] for z in p[1:]]
                # LAPACK's zgeev directly, as numpy's eigvals calls it (its wrapper costs
                # more than this 4 x 4 problem)
                roots, _, _, info = lapack.zgeev(comp, compute_vl=0, compute_vr=0,
                                                 overwrite_a=1)
                if info != 0:
                    raise np.linalg.LinAlgError("eigenvalues did not converge")
                cands.extend(cmath.phase(z) for z in roots.tolist())

    def f(r: float) -> float:
        cr, sr = math.cos(r), math.sin(r)
        return 0.5 * (k00 * cr * cr + 2.0 * k01 * cr * sr + k11 * sr * sr) + g0 * cr + g1 * sr + g

    # the fixed angles' cos and sin are constants (_FIXED_CS): the same f values, fewer calls
    vals = [0.5 * (k00 * cr * cr + 2.0 * k01 * cr * sr + k11 * sr * sr) + g0 * cr + g1 * sr + g
            for cr, sr in _FIXED_CS]
    vals += [f(r) for r in cands[4:]]
    best = vals.index(min(vals))
    r, fr = cands[best], vals[best]
    for _ in range(3):  # Newton on f'(rho) = 0 around the global candidate
        s1, c1, s2, c2 = math.sin(r), math.cos(r), math.sin(2 * r), math.cos(2 * r)
        d1 = A * s2 + B * c2 + C * c1 + D * s1
        d2 = 2 * A * c2 - 2 * B * s2 - C * s1 + D * c1
        if d2 <= 1e-12:
            break
        step = d1 / d2
        if abs(step) > 0.1:
            break
        r_new = r - step
        f_new = f(r_new)
        if f_new > fr:
            break
        r, fr = r_new, f_new
    return fr, r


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
    h, rho, gx, gy, dphii, dphij = pair_barrier_terms(pose_i, axes_i, pose_j, axes_j)
    return PairBarrier(h=h, rho=rho, dh_dpi=np.array([-gx, -gy]), dh_dphii=dphii,
                       dh_dpj=np.array([gx, gy]), dh_dphij=dphij)


def pair_barrier_terms(pose_i: np.ndarray, axes_i: np.ndarray, pose_j: np.ndarray,
                       axes_j: np.ndarray) -> tuple[float, float, float, float, float, float]:
    """`pair_barrier` in plain floats: (h, rho*, g_x, g_y, dh/dphi_i, dh/dphi_j) with
    dh/dp_i = -g, dh/dp_j = g (4.15)-(4.16)."""
    ai, bi = float(axes_i[0]), float(axes_i[1])
    aj, bj = float(axes_j[0]), float(axes_j[1])
    phi_i, phi_j = float(pose_i[2]), float(pose_j[2])
    h00, h01, h11 = quadratic_form(phi_i, ai, bi)  # H_i (4.8)
    cj, sj = math.cos(phi_j), math.sin(phi_j)
    # A = R(phi_j) diag(a_j, b_j): E_j(rho) - p_i = c + A s
    a00, a01, a10, a11 = cj * aj, -sj * bj, sj * aj, cj * bj
    cx, cy = float(pose_j[0]) - float(pose_i[0]), float(pose_j[1]) - float(pose_i[1])
    ha00, ha01 = h00 * a00 + h01 * a10, h00 * a01 + h01 * a11  # H A
    ha10, ha11 = h01 * a00 + h11 * a10, h01 * a01 + h11 * a11
    hcx, hcy = h00 * cx + h01 * cy, h01 * cx + h11 * cy  # H c
    k00 = a00 * ha00 + a10 * ha10  # A' H A
    k01 = a00 * ha01 + a10 * ha11
    k11 = a01 * ha01 + a11 * ha11
    h, rho = _trig_min(k00, k01, k11, a00 * hcx + a10 * hcy, a01 * hcx + a11 * hcy,
                       0.5 * (cx * hcx + cy * hcy) - 0.5)
    lx, ly = aj * math.cos(rho), bj * math.sin(rho)
    dx, dy = cx + cj * lx - sj * ly, cy + sj * lx + cj * ly  # delta_i* = E_j(rho*) - p_i
    gx, gy = h00 * dx + h01 * dy, h01 * dx + h11 * dy  # g = H delta
    ex, ey = -sj * lx - cj * ly, cj * lx - sj * ly  # dE_j/dphi_j = R(phi_j) S local (4.14)
    return h, rho, gx, gy, dh_dphi_xy(dx, dy, phi_i, ai, bi), ex * gx + ey * gy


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
