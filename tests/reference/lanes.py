"""Lane-limit (spline) barriers hs_ik = min_rho h_i(B_k(rho))  (4.19)-(4.22).

A lane limit B_k is a clamped B-spline (control points + degree, scipy BSpline). On each knot
span B_k is a polynomial, so h_i(B_k(rho)) is a polynomial of degree 2p there: its minimum over
the span is at an end or at a real root of its derivative in the span. All roots of all spans
are found at once (eigenvalues of the stacked companion matrices), so the minimum is global.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.polynomial import polynomial as npoly
from scipy.interpolate import BSpline, PPoly
from scipy.optimize import minimize_scalar

from shoal.errors import ScenarioError
from shoal.geometry.paths import clamped_knots

from .ellipse import Ellipse, dh_dphi, ellipse_matrix, point_distance


class SplineCurve:
    """A planar B-spline with its piecewise-polynomial form, for exact minimum searches."""

    def __init__(self, spline: BSpline) -> None:
        self.spline = spline
        t, c, k = spline.t, np.asarray(spline.c, float), spline.k
        px = PPoly.from_spline(BSpline(t, c[:, 0], k))
        py = PPoly.from_spline(BSpline(t, c[:, 1], k))
        keep = np.flatnonzero(np.diff(px.x) > 0)
        self.breaks = px.x  # spans [x[j], x[j+1]] of positive length are in `keep`
        self.start = px.x[keep]
        self.width = np.diff(px.x)[keep]
        # local-variable coefficients, lowest order first, per span: shape (spans, k+1)
        cx, cy = px.c[::-1, keep].T, py.c[::-1, keep].T
        self.cx, self.cy = cx, cy
        self.xx = np.array([np.convolve(a, a) for a in cx])  # untrimmed products
        self.xy = np.array([np.convolve(a, b) for a, b in zip(cx, cy, strict=True)])
        self.yy = np.array([np.convolve(b, b) for b in cy])
        self.domain = (float(t[k]), float(t[-k - 1]))

    @staticmethod
    def from_control_points(control_points: Any, degree: int) -> SplineCurve:
        c = np.asarray(control_points, float)
        if c.ndim != 2 or c.shape[1] != 2 or len(c) < 2:
            raise ValueError("control_points must be a list of at least two [x, y]")
        if not 1 <= degree < len(c):
            raise ValueError(f"degree must be in [1, {len(c) - 1}] for {len(c)} control points")
        return SplineCurve(BSpline(clamped_knots(len(c), degree), c, degree))

    def point(self, rho: float | np.ndarray) -> np.ndarray:
        return np.asarray(self.spline(rho))

    def min_quadratic(self, H: np.ndarray, center: np.ndarray) -> tuple[float, float]:
        """Global min over rho of 1/2 (B(rho) - center)' H (B(rho) - center) - 1/2 (4.19).
        Returns (h_min, rho_min)."""
        px, py = center
        one = np.zeros_like(self.xx)
        one[:, 0] = 1.0
        x = _pad(self.cx, self.xx.shape[1])
        y = _pad(self.cy, self.xx.shape[1])
        # (x - px)^2 H11 + 2 (x - px)(y - py) H12 + (y - py)^2 H22, as polynomials per span
        q = (H[0, 0] * (self.xx - 2 * px * x + px**2 * one)
             + 2 * H[0, 1] * (self.xy - py * x - px * y + px * py * one)
             + H[1, 1] * (self.yy - 2 * py * y + py**2 * one))
        poly = 0.5 * q - 0.5 * one
        cands_span, cands_t = [], []
        n = len(self.start)
        cands_span.extend(range(n))
        cands_t.extend([0.0] * n)
        cands_span.extend(range(n))
        cands_t.extend(self.width)
        for j, t in _span_roots(poly, self.width):
            cands_span.append(j)
            cands_t.append(t)
        js = np.asarray(cands_span)
        ts = np.asarray(cands_t)
        vals = _polyval_rows(poly[js], ts)
        best = int(np.argmin(vals))
        return float(vals[best]), float(self.start[js[best]] + ts[best])


def _pad(c: np.ndarray, n: int) -> np.ndarray:
    out = np.zeros((c.shape[0], n))
    out[:, : c.shape[1]] = c
    return out


def _polyval_rows(coef: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Evaluate row-wise polynomials (lowest order first) at one t per row (Horner)."""
    acc = np.zeros(len(t))
    for i in range(coef.shape[1] - 1, -1, -1):
        acc = acc * t + coef[:, i]
    return acc


def _span_roots(poly: np.ndarray, width: np.ndarray) -> list[tuple[int, float]]:
    """Real roots in [0, width_j] of the derivative of each span polynomial."""
    d = poly[:, 1:] * np.arange(1, poly.shape[1])  # derivative coefficients, lowest first
    out: list[tuple[int, float]] = []
    for j, row in enumerate(d):
        nz = np.flatnonzero(np.abs(row) > 1e-14 * max(np.abs(row).max(), 1e-300))
        if nz.size == 0 or nz[-1] == 0:
            continue
        roots = npoly.polyroots(row[: nz[-1] + 1])
        real = roots.real[np.abs(roots.imag) <= 1e-9 * (1 + np.abs(roots.real))]
        for r in real[(real >= 0) & (real <= width[j])]:
            out.append((j, float(r)))
    return out


@dataclass(frozen=True)
class LaneBarrier:
    """hs_ik (4.19) with its derivatives (4.20) at the minimiser rho*."""

    h: float
    rho: float
    dh_dp: np.ndarray
    dh_dphi: float

    def row(self, phi: float) -> np.ndarray:
        """Coefficients of u = [v_f, omega] in hs_ik dot (4.21)."""
        return np.array([self.dh_dp @ [np.cos(phi), np.sin(phi)], self.dh_dphi])


def lane_barrier(curve: SplineCurve, pose: np.ndarray, axes: np.ndarray) -> LaneBarrier:
    """hs_ik for a vehicle body ellipse centred at pose[:2] with heading pose[2] (4.19)-(4.20)."""
    axes = np.asarray(axes, float)
    H = ellipse_matrix(pose[2], axes)
    h, rho = curve.min_quadratic(H, np.asarray(pose[:2], float))
    delta = curve.point(rho) - pose[:2]  # delta_i* = B_k(rho*) - p_i
    return LaneBarrier(h=h, rho=rho, dh_dp=-H @ delta, dh_dphi=dh_dphi(delta, pose[2], axes))


def curve_crosses(curve: SplineCurve, e: Ellipse) -> bool:
    """Exact: the curve enters the ellipse interior iff min h < 0 (4.19)."""
    return curve.min_quadratic(e.H, e.center)[0] < 0


def curve_clearance(curve: SplineCurve, e: Ellipse, samples_per_span: int = 8) -> float:
    """Distance (m) from the ellipse to the curve, 0 if the curve enters it.

    Exact point-ellipse distances (`point_distance`) along the curve; the 1-D minimum over rho
    is bracketed by sampling each knot span (and the exact barrier minimiser) and refined with
    scipy's bounded scalar minimiser.
    """
    h, rho_h = curve.min_quadratic(e.H, e.center)
    if h < 0:
        return 0.0
    lo, hi = curve.domain
    grid = np.unique(np.concatenate(
        [np.linspace(s, s + w, samples_per_span + 1) for s, w in zip(curve.start, curve.width,
                                                                      strict=True)]
        + [[rho_h]]))
    dist = lambda r: point_distance(e, curve.point(float(r)))
    vals = np.array([dist(r) for r in grid])
    i = int(np.argmin(vals))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    if b <= a:
        return float(vals[i])
    res = minimize_scalar(dist, bounds=(max(a, lo), min(b, hi)), method="bounded",
                          options={"xatol": 1e-10})
    return float(min(res.fun, vals[i]))


def lanes_from_scenario(scenario: dict[str, Any]) -> dict[int, SplineCurve]:
    """The [[lanes]] tables: id (default index+1), control_points [[x, y], ...], degree (3)."""
    out: dict[int, SplineCurve] = {}
    for i, table in enumerate(scenario.get("lanes", [])):
        key = f"lanes[{i}]"
        for k in table:
            if k not in ("id", "control_points", "degree", "name"):
                raise ScenarioError(f"{key}.{k}", "unknown key (id, name, control_points, degree)")
        lid = table.get("id", i + 1)
        if isinstance(lid, bool) or not isinstance(lid, int) or lid in out:
            raise ScenarioError(f"{key}.id", f"expected a unique integer, got {lid!r}")
        if "control_points" not in table:
            raise ScenarioError(f"{key}.control_points", "required")
        degree = table.get("degree", 3)
        if isinstance(degree, bool) or not isinstance(degree, int):
            raise ScenarioError(f"{key}.degree", f"expected an integer, got {degree!r}")
        try:
            out[lid] = SplineCurve.from_control_points(table["control_points"], degree)
        except (TypeError, ValueError) as exc:
            raise ScenarioError(f"{key}.control_points", str(exc)) from None
    return out
