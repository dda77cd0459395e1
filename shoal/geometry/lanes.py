"""Lane-limit (spline) barriers hs_ik = min_rho h_i(B_k(rho))  (4.19)-(4.22).

A lane limit B_k is a clamped B-spline (control points + degree, scipy BSpline). On each knot
span B_k is a polynomial, so h_i(B_k(rho)) is a polynomial of degree 2p there: its minimum over
the span is at an end or at a real root of its derivative in the span. All roots of all spans
are found at once (eigenvalues of the stacked companion matrices), so the minimum is global.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.interpolate import BSpline, PPoly
from scipy.linalg import lapack
from scipy.optimize import minimize_scalar

from shoal.errors import ScenarioError
from shoal.geometry.ellipse import Ellipse, dh_dphi_xy, point_distance, quadratic_form
from shoal.geometry.paths import clamped_knots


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
        self._table: SpanTable | None = None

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
        if self._table is None:
            self._table = SpanTable((self,))
        m = self._table.minima(float(H[0, 0]), float(H[0, 1]), float(H[1, 1]),
                               float(center[0]), float(center[1]))[0]
        return m.h, m.rho


@dataclass(frozen=True)
class SpanMinimum:
    """The minimum of (4.19) over one curve: value, minimiser, and the point B(rho*)."""

    h: float
    rho: float
    x: float
    y: float


class SpanTable:
    """The spans of several curves stacked, for the minima of (4.19) over each at once.

    On each span, h(B(rho)) is a polynomial of degree 2k in the local parameter; its minimum is
    at a span end or at a real root of its derivative in the span. The span polynomials of
    all curves come from one matrix product, the derivative roots from the eigenvalues of
    their companion matrices (built as numpy's `polyroots` builds them).

    Broad phase, exact: the Bernstein coefficients b of a span's polynomial on [0, 1] bound it
    from below (convex hull property), b_0 and b_last are its values at the span ends, and
    diff(b) are (up to a positive factor) the Bernstein coefficients of its derivative. A span
    with min b above the least end value its curve attains (by more than rounding) holds
    neither the minimum nor a tie with it, and a span with diff(b) all of one sign (monotone:
    no stationary point inside) has its minimum at an end: neither needs roots. The candidates
    left, in their order (starts, ends, roots by span), give the minimum and minimiser of all
    candidates (the first of least value per curve)."""

    def __init__(self, curves: tuple[SplineCurve, ...]) -> None:
        self.curves = curves
        n = max(c.xx.shape[1] for c in curves)  # degree 2k + 1 coefficients, padded
        sizes = [len(c.start) for c in curves]
        self.first = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(int)
        self.ranges = [(int(f), int(f) + k) for f, k in zip(self.first, sizes, strict=True)]
        self.curve_of = np.repeat(np.arange(len(curves)), sizes)
        self.start = np.concatenate([c.start for c in curves])
        self.width = np.concatenate([c.width for c in curves])
        cat = lambda name: np.concatenate([_pad(getattr(c, name), n) for c in curves])
        xx, xy, yy, x, y = cat("xx"), cat("xy"), cat("yy"), cat("cx"), cat("cy")
        one = np.zeros_like(xx)
        one[:, 0] = 1.0
        # span polynomial = w @ basis, w = [h00/2, h01, h11/2, -(H p)_x, -(H p)_y, p'Hp/2 - 1/2]
        self.basis = np.stack([xx, xy, yy, x, y, one]).reshape(6, -1)
        self.n = n
        self.x, self.y = x, y
        self.deriv = np.arange(1, n, dtype=float)
        self.exps = np.arange(n)
        # power basis in the local parameter -> Bernstein basis on [0, 1], per span:
        # b_j = sum_i<=j C(j, i) / C(n-1, i) a_i w^i, as one (n x n) matrix per span
        conv_t = np.array([[math.comb(j, i) / math.comb(n - 1, i) if i <= j else 0.0
                            for j in range(n)] for i in range(n)])
        powers = self.width[:, None] ** np.arange(n)
        self.to_bern = powers[:, :, None] * conv_t  # (spans, n, n)
        self.width_list = self.width.tolist()
        self.curve_list = self.curve_of.tolist()
        self.start_list = self.start.tolist()
        self.xy = np.concatenate([x, y])  # B(rho*) of all curves from one einsum
        self.spans = len(self.start)

    def minima(self, h00: float, h01: float, h11: float, px: float, py: float
               ) -> list[SpanMinimum]:
        """Per curve, the global minimum over rho of 1/2 (B(rho) - p)' H (B(rho) - p) - 1/2
        for H = [[h00, h01], [h01, h11]] and p = (px, py) (4.19)."""
        hpx, hpy = h00 * px + h01 * py, h01 * px + h11 * py
        w = np.array([0.5 * h00, h01, 0.5 * h11, -hpx, -hpy, 0.5 * (px * hpx + py * hpy) - 0.5])
        poly = (w @ self.basis).reshape(-1, self.n)
        bern = np.matmul(poly[:, None, :], self.to_bern)[:, 0]  # (spans, n)
        starts, ends = poly[:, 0].tolist(), bern[:, -1].tolist()
        # per curve the first least start or end (starts before ends)
        best = []
        for lo, hi in self.ranges:
            s, e = starts[lo:hi], ends[lo:hi]
            ms, me = min(s), min(e)
            if ms <= me:
                j = lo + s.index(ms)
                best.append([ms, j, 0.0])
            else:
                j = lo + e.index(me)
                best.append([me, j, self.width_list[j]])
        # spans that can hold a value at or below the least end value (class docstring), and
        # whose derivative changes sign (all of one sign, by more than rounding: monotone);
        # the value test first, so that the monotone test sees the few spans left
        curve_of = self.curve_list
        lows = bern.min(axis=1).tolist()
        near = [k for k, low in enumerate(lows)
                if low <= (b := best[curve_of[k]][0]) + 1e-9 * (1.0 + abs(b))]
        if near:
            sub = bern[near]
            slope = sub[:, 1:] - sub[:, :-1]
            tol = 1e-12 * np.abs(sub).max(axis=1, keepdims=True)
            monotone = ((slope > tol).all(axis=1) | (slope < -tol).all(axis=1)).tolist()
            start = [k for k, mono in zip(near, monotone, strict=True) if not mono]
        else:
            start = []
        if start:
            coeffs = poly[start]
            rows = coeffs.tolist()
            for k, t in _span_roots(coeffs, self.width[start], self.deriv):
                v = 0.0
                for a in reversed(rows[k]):  # the span polynomial at t (Horner)
                    v = v * t + a
                b = best[curve_of[start[k]]]
                if v < b[0]:  # roots come after every start and end: strictly less
                    b[:] = v, start[k], t
        sp = [b[1] for b in best]
        tp = np.array([b[2] for b in best])[:, None] ** self.exps
        # x and y rows in one einsum (each row's sum of products is the one it had alone)
        bxy = np.einsum("ij,ij->i", self.xy[sp + [j + self.spans for j in sp]],
                        np.concatenate([tp, tp])).tolist()
        k, start = len(best), self.start_list
        return [SpanMinimum(float(v), start[j] + t, bxy[i], bxy[k + i])
                for i, (v, j, t) in enumerate(best)]


_TABLES: dict[tuple[int, ...], SpanTable] = {}


def span_table(curves: tuple[SplineCurve, ...]) -> SpanTable:
    """The SpanTable of these curves, built once (the table keeps them alive, so their ids
    stay theirs while it is cached)."""
    key = tuple(id(c) for c in curves)
    table = _TABLES.get(key)
    if table is None:
        if len(_TABLES) >= 64:
            _TABLES.pop(next(iter(_TABLES)))
        table = _TABLES[key] = SpanTable(curves)
    return table


def _pad(c: np.ndarray, n: int) -> np.ndarray:
    out = np.zeros((c.shape[0], n))
    out[:, : c.shape[1]] = c
    return out


def _span_roots(poly: np.ndarray, width: np.ndarray, deriv: np.ndarray | None = None
                ) -> list[tuple[int, float]]:
    """Real roots in [0, width_j] of the derivative of each span polynomial, as (row, root)
    pairs in row order, each row's roots ascending.

    Each row's roots are the eigenvalues of its companion matrix, built as numpy's
    `polyroots` builds it: rotated by 180 degrees (ones above the diagonal, the scaled
    coefficients, highest first, in the first column), which keeps a small root accurate next
    to a huge one (a leading coefficient at rounding level); taken from LAPACK's dgeev directly
    (numpy's batched eigvals and its complex sort cost more than the few small matrices
    here). A degree-1 derivative has its one root."""
    if deriv is None:
        deriv = np.arange(1, poly.shape[1], dtype=float)
    out: list[tuple[int, float]] = []
    for row, (d, w) in enumerate(zip((poly[:, 1:] * deriv).tolist(), width.tolist(),
                                     strict=True)):
        # a coefficient whose term stays below 1e-14 of the largest over the span is taken as
        # 0 (the degree drops): a straight span's rounding-level leading coefficient would
        # otherwise make its small root inaccurate (measured 8e-3 off in h)
        scaled = [abs(x) * w**i for i, x in enumerate(d)]
        small = 1e-14 * max(scaled)
        dg = len(d) - 1
        while dg > 0 and not scaled[dg] > small:
            dg -= 1
        if dg == 1:
            r = -d[0] / d[1]
            if 0 <= r <= w:
                out.append((row, r))
        elif dg > 1:
            mat = _companion(dg)
            mat[:, 0] = [-x / d[dg] for x in d[dg - 1::-1]]
            wr, wi, _, _, info = lapack.dgeev(mat, compute_vl=0, compute_vr=0, overwrite_a=1)
            if info != 0:
                raise np.linalg.LinAlgError("eigenvalues did not converge")
            out.extend((row, r) for r, i in sorted(zip(wr.tolist(), wi.tolist(), strict=True))
                       if abs(i) <= 1e-9 * (1 + abs(r)) and 0 <= r <= w)
    return out


_COMPANIONS: dict[int, np.ndarray] = {}


def _companion(dg: int) -> np.ndarray:
    """A fresh (Fortran-ordered) dg x dg matrix with ones above the diagonal, else zeros."""
    base = _COMPANIONS.get(dg)
    if base is None:
        base = _COMPANIONS[dg] = np.eye(dg, k=1, order="F")
    return base.copy(order="F")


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
    return lane_barriers((curve,), pose, axes)[0]


def lane_barriers(curves: tuple[SplineCurve, ...], pose: np.ndarray, axes: np.ndarray
                  ) -> list[LaneBarrier]:
    """`lane_barrier` for several curves at once (one `SpanTable` pass)."""
    return [LaneBarrier(h=h, rho=rho, dh_dp=np.array([gx, gy]), dh_dphi=dphi)
            for h, rho, gx, gy, dphi in lane_barrier_terms(curves, pose, axes)]


def lane_barrier_terms(curves: tuple[SplineCurve, ...], pose: np.ndarray, axes: np.ndarray
                       ) -> list[tuple[float, float, float, float, float]]:
    """(hs_ik, rho*, dhs/dp_x, dhs/dp_y, dhs/dphi) per curve, in plain floats (4.19)-(4.20):
    `lane_barriers` without the objects (the controllers' hot path)."""
    a, b = float(axes[0]), float(axes[1])
    phi = float(pose[2])
    h00, h01, h11 = quadratic_form(phi, a, b)  # H (4.8)
    px, py = float(pose[0]), float(pose[1])
    out = []
    for m in span_table(curves).minima(h00, h01, h11, px, py):
        dx, dy = m.x - px, m.y - py  # delta_i* = B_k(rho*) - p_i
        out.append((m.h, m.rho, -(h00 * dx + h01 * dy), -(h01 * dx + h11 * dy),
                    dh_dphi_xy(dx, dy, phi, a, b)))
    return out


def curve_crosses(curve: SplineCurve, e: Ellipse) -> bool:
    """Exact: the curve enters the ellipse interior iff min h < 0 (4.19)."""
    return curve.min_quadratic(e.H, e.center)[0] < 0


def _point_distances(e: Ellipse, q: np.ndarray) -> np.ndarray:
    """`point_distance` for many points q (P, 2) at once (0 inside the ellipse): the same
    quartic per point (see `trig_quadratic_min`; here K = diag(2a^2, 2b^2)), its roots by one
    batched eigenvalue call on the companion matrices numpy's `roots` builds, the same fixed
    candidate angles and Newton polish. Hand-written because `point_distance` takes one point
    and costs ~0.1 ms in Python; tested against it."""
    q = np.atleast_2d(np.asarray(q, float))
    a, b = float(e.axes[0]), float(e.axes[1])
    cos, sin = np.cos(e.angle), np.sin(e.angle)
    c = e.center - q  # E(rho) - q = c + A s, A = R diag(a, b)
    kx, ky = 2 * a * (cos * c[:, 0] + sin * c[:, 1]), 2 * b * (-sin * c[:, 0] + cos * c[:, 1])
    k0 = np.einsum("pi,pi->p", c, c)
    A, C, D = b * b - a * a, ky, -kx  # f' = A sin 2rho + C cos rho + D sin rho (B = 0)
    coeffs = np.stack([np.full(len(q), A / 2j), C / 2 + D / 2j, np.zeros(len(q)),
                       C / 2 - D / 2j, np.full(len(q), -A / 2j)], axis=1)
    coeffs = coeffs / np.abs(coeffs).max(axis=1, keepdims=True)
    comp = np.zeros((len(q), 4, 4), complex)
    comp[:, np.arange(1, 4), np.arange(3)] = 1.0
    comp[:, 0, :] = -coeffs[:, 1:] / coeffs[:, :1]
    quartic = np.abs(coeffs[:, 0]) > 1e-13  # else a lower degree: the scalar routine below
    rho = np.zeros((len(q), 8))
    rho[:, :4] = [0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi]
    rho[quartic, 4:] = np.angle(np.linalg.eigvals(comp[quartic]))

    def f(r: np.ndarray) -> np.ndarray:  # ||c + A s||^2 at angles r (P, m)
        cr, sr = np.cos(r), np.sin(r)
        return a * a * cr * cr + b * b * sr * sr + kx[:, None] * cr + ky[:, None] * sr \
            + k0[:, None]

    r = rho[np.arange(len(q)), np.argmin(f(rho), axis=1)]
    live = np.ones(len(q), bool)
    for _ in range(3):  # Newton on f'(rho) = 0, stopping per point as trig_quadratic_min does
        d1 = A * np.sin(2 * r) + C * np.cos(r) + D * np.sin(r)
        d2 = 2 * A * np.cos(2 * r) - C * np.sin(r) + D * np.cos(r)
        step = d1 / np.where(d2 > 1e-12, d2, 1.0)
        r_new = r - step
        live &= (d2 > 1e-12) & (np.abs(step) <= 0.1)
        live &= f(r_new[:, None])[:, 0] <= f(r[:, None])[:, 0]
        r = np.where(live, r_new, r)
    out = np.sqrt(np.maximum(f(r[:, None])[:, 0], 0.0))
    out[0.5 * np.einsum("pi,ij,pj->p", c, e.H, c) - 0.5 <= 0] = 0.0  # inside: 0
    for i in np.flatnonzero(~quartic):
        out[i] = point_distance(e, q[i])
    return out


def curve_clearance(curve: SplineCurve, e: Ellipse, samples_per_span: int = 8) -> float:
    """Distance (m) from the ellipse to the curve, 0 if the curve enters it.

    Exact point-ellipse distances along the curve; the 1-D minimum over rho is bracketed by
    sampling the knot spans that can hold it (and the exact barrier minimiser) and refined with
    scipy's bounded scalar minimiser. The distance at the barrier minimiser bounds the minimum
    from above; a span lies in the box of its k + 1 control points, whose points are at least
    (box distance - a) from the ellipse, and at least (r - 1) b_min if the box is r away in the
    ellipse's scaled frame (docs/safety.md "World safety check"): a span whose bound is above
    the upper bound is not sampled.
    """
    h, rho_h = curve.min_quadratic(e.H, e.center)
    if h < 0:
        return 0.0
    lo, hi = curve.domain
    upper = point_distance(e, curve.point(rho_h))
    c, k = np.asarray(curve.spline.c, float), curve.spline.k
    knots = np.flatnonzero(np.diff(curve.breaks) > 0)  # the knot span of each curve span
    hull = c[np.clip(knots[:, None] + np.arange(-k, 1), 0, len(c) - 1)]  # (spans, k + 1, 2)
    cos, sin = np.cos(e.angle), np.sin(e.angle)
    rel = hull - e.center
    scaled = np.stack([(cos * rel[..., 0] + sin * rel[..., 1]) / e.axes[0],
                       (-sin * rel[..., 0] + cos * rel[..., 1]) / e.axes[1]], axis=-1)

    def box_gap(p: np.ndarray) -> np.ndarray:
        g = np.maximum(np.maximum(p.min(axis=1), -p.max(axis=1)), 0.0)
        return np.hypot(g[:, 0], g[:, 1])

    bound = np.maximum(box_gap(rel) - e.axes.max(), (box_gap(scaled) - 1) * e.axes.min())
    clamped = (knots >= k) & (knots < len(c))  # the hull property needs the span's own points
    near = ~clamped | (bound <= upper)
    # every span's samples (the bracket's neighbours), evaluated on the spans that can hold
    # the minimum; the others are > upper >= the value at rho_h, so never the argmin
    samples = [np.linspace(s, s + w, samples_per_span + 1) for s, w in zip(
        curve.start, curve.width, strict=True)]
    grid = np.unique(np.concatenate(samples + [[rho_h]]))
    take = np.isin(grid, np.concatenate([samples[j] for j in np.flatnonzero(near)] + [[rho_h]]))
    vals = np.full(len(grid), np.inf)
    vals[take] = _point_distances(e, curve.point(grid[take]))
    i = int(np.argmin(vals))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    if b <= a:
        return float(vals[i])
    res = minimize_scalar(lambda r: point_distance(e, curve.point(float(r))),  # scalar: 4x faster
                          bounds=(max(a, lo), min(b, hi)), method="bounded",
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
