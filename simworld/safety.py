"""The world's independent safety check: every physics step, the TRUE body ellipses
are tested exactly against each other, against the obstacle ellipses and against the lane
limits, and the minimum clearance and every violation are recorded.

* vehicle-vehicle and vehicle-obstacle: exact overlap (`overlap`: h_ij < 0 from the global
  solver of 4.11, or containment); clearance = signed ellipse distance (`clearance`).
* vehicle-lane: exact crossing (global spline minimum of 4.19 below 0); clearance =
  `curve_clearance`.
* Obstacle ellipse: fitted to the obstacle's true bounding box with [safety].obstacle_axis_ratio
  (the shape the vessel's safety filter must keep out of, sec. 4.1).
* barrier_min per class: min over steps of the barrier values of the true geometry: the pair
  barrier (4.11) taken both ways round, and hs_ik (4.19).

Broad phase (docs/safety.md "World safety check"): rigorous lower bounds of every pair's
barrier and clearance, for all vehicle pairs, vehicle-obstacle pairs and vehicle-lane pairs at
once in numpy. A pair reaches the exact calls only if it could touch or lower a minimum of its
class, so every reported number is the brute force's (`broad_phase=False`: every exact call on
every pair, every step).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
from scipy.interpolate import BSpline, insert

from shoal.defaults import setting
from shoal.geometry.body import vehicle_body
from shoal.geometry.ellipse import Ellipse, box_corners, clearance, fit_to_box, pair_barrier
from shoal.geometry.frames import wrap_angle
from shoal.geometry.lanes import SplineCurve, curve_clearance, lane_barrier, lanes_from_scenario
from simworld.perception import obstacles_from_scenario

MAX_EVENTS = 200
# Lane spans are refined (knot insertion) until each span's control polygon is at most this
# long: the hull of a span is then close to the curve, so the lane bound is tight. A cost knob
# only: the bounds stay rigorous for any length, results never depend on it.
LANE_PIECE_M = 1.0


def scaling(angles: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """(n, 2, 2) maps L = diag(1/a, 1/b) R(angle)' with h(p) = |L (p - c)|^2 / 2 - 1/2 (4.3)."""
    cos, sin = np.cos(angles), np.sin(angles)
    rows = np.stack([np.stack([cos, sin], -1), np.stack([-sin, cos], -1)], -2)  # R'
    return rows / axes[:, :, None]


def h_from_radius(r: np.ndarray) -> np.ndarray:
    """Barrier bound from a lower bound r of |L (p - c)| over the other set (4.3)."""
    return 0.5 * np.maximum(r, 0.0) ** 2 - 0.5


def clearance_from_h(h: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance lower bound when the other set lies in {h_e >= h}: it is outside the ellipse
    scaled by k = sqrt(2h + 1) = e + (k - 1) e, which contains e grown by (k - 1) b_min
    (-inf for h <= 0: no bound)."""
    return np.where(h > 0, (np.sqrt(2 * np.maximum(h, 0.0) + 1) - 1) * b, -np.inf)


def pair_bounds(c1: np.ndarray, L1: np.ndarray, ax1: np.ndarray, c2: np.ndarray,
                L2: np.ndarray, ax2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower bounds of min(h_12, h_21) (4.11) and of the clearance, for P ellipse pairs at once.

    E_j lies in the disc (c_j, a_j); |L_i x| >= |x| / a_i and the disc maps into a disc of
    radius a_j / b_i, so |L_i (x - c_i)| >= max(|c_j - c_i| - a_j) / a_i, |L_i (c_j - c_i)| -
    a_j / b_i). Clearance >= d - a_1 - a_2; and if c_i is outside the disc (c_j, a_j) (so e_j
    does not contain e_i) while h_ij > 0, e_j lies outside e_i scaled by sqrt(2 h_ij + 1)
    (`clearance_from_h`). A pair with clearance bound > 0 cannot overlap.
    """
    delta = c2 - c1
    d = np.hypot(delta[:, 0], delta[:, 1])
    a1, b1, a2, b2 = ax1.max(1), ax1.min(1), ax2.max(1), ax2.min(1)
    s12 = np.linalg.norm(np.einsum("pij,pj->pi", L1, delta), axis=1)
    s21 = np.linalg.norm(np.einsum("pij,pj->pi", L2, delta), axis=1)
    h12 = h_from_radius(np.maximum((d - a2) / a1, s12 - a2 / b1))
    h21 = h_from_radius(np.maximum((d - a1) / a2, s21 - a1 / b2))
    c = np.maximum.reduce([d - a1 - a2, np.where(d > a2, clearance_from_h(h12, b1), -np.inf),
                           np.where(d > a1, clearance_from_h(h21, b2), -np.inf)])
    return np.minimum(h12, h21), c


def lane_hulls(curve: SplineCurve, piece: float = LANE_PIECE_M) -> np.ndarray:
    """(spans, k + 1, 2): control points of every span of the curve refined by knot insertion
    (scipy `insert`, the same curve) until each span's control polygon is <= `piece` long.
    Each span lies in the convex hull of its k + 1 control points (B-spline property)."""
    spl = curve.spline
    t, c, k = spl.t, np.asarray(spl.c, float), spl.k
    new = []
    for m in np.flatnonzero(np.diff(t) > 0):
        if not k <= m < len(c):
            raise ValueError("lane spline must be clamped (span outside its control points)")
        length = float(np.sum(np.linalg.norm(np.diff(c[m - k:m + 1], axis=0), axis=1)))
        pieces = max(1, int(np.ceil(length / piece)))
        new.extend(np.linspace(t[m], t[m + 1], pieces + 1)[1:-1])
    fine = BSpline(t, c, k)
    for x in new:
        fine = insert(float(x), fine)
    tf, n = fine.t, len(fine.t) - k - 1
    cf = np.asarray(fine.c, float)[:n]
    spans = [m for m in np.flatnonzero(np.diff(tf) > 0) if k <= m < n]
    return np.stack([cf[m - k:m + 1] for m in spans])


def _box_radius(q: np.ndarray) -> np.ndarray:
    """Distance from the origin to the box of the points q[..., K, 2] (over K)."""
    gap = np.maximum(np.maximum(q.min(axis=-2), -q.max(axis=-2)), 0.0)
    return np.hypot(gap[..., 0], gap[..., 1])


class SafetyMonitor:
    def __init__(self, scenario: dict[str, Any], broad_phase: bool = True) -> None:
        vehicles = scenario["vehicles"]
        self.ids = [v["id"] for v in vehicles]
        self.bodies = [vehicle_body(v, scenario, f"vehicles[{i}]") for i, v in enumerate(vehicles)]
        n = len(self.bodies)
        self.axes = np.array([b.axes for b in self.bodies], float).reshape(n, 2)
        self.offsets = np.array([b.offset for b in self.bodies], float)
        self.pairs = np.triu_indices(n, 1)
        self.obstacles = obstacles_from_scenario(scenario)
        self.ratio = float(setting(scenario, "safety.obstacle_axis_ratio"))
        self.lanes = lanes_from_scenario(scenario)
        self.lane_ids = list(self.lanes)
        hulls = [lane_hulls(c) for c in self.lanes.values()]
        width = max([h.shape[1] for h in hulls], default=1)  # pad to one degree: repeat points
        self.hulls = np.concatenate([np.concatenate([h, np.repeat(h[:, -1:], width - h.shape[1],
                                                                 axis=1)], axis=1)
                                     for h in hulls]) if hulls else np.zeros((0, 1, 2))
        self.hull_start = np.cumsum([0] + [len(h) for h in hulls[:-1]])
        self.hull_stop = np.cumsum([len(h) for h in hulls])
        self.box_lo, self.box_hi = self.hulls.min(axis=1), self.hulls.max(axis=1)  # (spans, 2)
        self.broad_phase = broad_phase
        self.exact_calls = 0  # pairs (and vehicle-lane pairs) that passed the broad phase
        self.skipped = 0
        self.violations = 0
        self.violation_steps = 0
        self.events: list[dict[str, Any]] = []
        self.min_clearance: dict[str, float | None] = {"vehicle": None, "obstacle": None,
                                                       "lane": None}
        self.barrier_min: dict[str, float | None] = {"vehicle": None, "obstacle": None,
                                                     "lane": None}
        self._overlapping: set[tuple[str, int, int]] = set()
        # the last exact clearance of each pair and where its ellipses were then: moving by
        # |dc| + a_max |dpsi| moves every point of an ellipse by at most that much, so the
        # clearance now is >= the last one minus the motions since (a Lipschitz bound)
        self._last: dict[tuple[str, int, int], tuple[float, list[Ellipse]]] = {}

    def _moved_bound(self, key: tuple[str, int, int], now: list[Ellipse]) -> float:
        last = self._last.get(key)
        if last is None:
            return -np.inf
        c, then = last
        move = 0.0
        for e0, e1 in zip(then, now, strict=True):
            turn = abs(wrap_angle(e1.angle - e0.angle))
            move += float(np.hypot(*(e1.center - e0.center))) + float(max(e1.axes)) * turn
        return c - move

    def _exact_clearance(self, key: tuple[str, int, int], ellipses: list[Ellipse],
                         value: float) -> float:
        self._last[key] = (value, ellipses)
        return value

    def obstacle_ellipses(self, obstacle_poses: np.ndarray | None) -> list[Ellipse]:
        if not self.obstacles:
            return []
        poses = np.zeros((0, 3)) if obstacle_poses is None else np.atleast_2d(obstacle_poses)
        return [fit_to_box(box_corners(p[:2], o.length, o.width, p[2]), self.ratio)
                for o, p in zip(self.obstacles, poses, strict=True)]

    def check(self, t: float, poses: np.ndarray, obstacle_poses: np.ndarray | None = None) -> None:
        poses = np.atleast_2d(np.asarray(poses, float))
        angles = poses[:, 2]
        centers = poses[:, :2] + self.offsets[:, None] * np.c_[np.cos(angles), np.sin(angles)]
        L = scaling(angles, self.axes)
        now: set[tuple[str, int, int]] = set()
        body = [Ellipse(centers[i], self.axes[i], float(angles[i])) for i in range(len(poses))]
        i, j = self.pairs
        if len(i):
            hb, cb = pair_bounds(centers[i], L[i], self.axes[i], centers[j], L[j],
                                 self.axes[j])
            for k in self._candidates("vehicle", hb, cb, cb > 0):
                self._pair(t, "vehicle", self.ids[i[k]], self.ids[j[k]], body[i[k]],
                           body[j[k]], now)
        obst = self.obstacle_ellipses(obstacle_poses)
        if obst and len(poses):
            oc = np.array([e.center for e in obst])
            oax = np.array([e.axes for e in obst])
            oL = scaling(np.array([e.angle for e in obst]), oax)
            vi, oi = (g.ravel() for g in np.meshgrid(np.arange(len(poses)), np.arange(len(obst)),
                                                      indexing="ij"))
            hb, cb = pair_bounds(centers[vi], L[vi], self.axes[vi], oc[oi], oL[oi], oax[oi])
            for k in self._candidates("obstacle", hb, cb, cb > 0):
                self._pair(t, "obstacle", self.ids[vi[k]], self.obstacles[oi[k]].id,
                           body[vi[k]], obst[oi[k]], now)
        if self.lanes and len(poses):
            self._lanes(t, centers, L, body, now)
        for key in sorted(now - self._overlapping):
            self.violations += 1
            if len(self.events) < MAX_EVENTS:
                self.events.append({"t": float(t), "kind": key[0], "a": key[1], "b": key[2]})
        self.violation_steps += bool(now)
        self._overlapping = now

    def _lanes(self, t: float, centers: np.ndarray, L: np.ndarray, body: list[Ellipse],
               now: set[tuple[str, int, int]]) -> None:
        hb = self.lane_bounds(centers, L).ravel()
        cb = clearance_from_h(hb, np.repeat(self.axes.min(1), len(self.lane_ids)))
        for k in self._candidates("lane", hb, cb, hb > 0):
            v, lid = divmod(int(k), len(self.lane_ids))
            curve, e = self.lanes[self.lane_ids[lid]], body[v]
            h = lane_barrier(curve, np.r_[e.center, e.angle], e.axes).h
            self._update("barrier_min", "lane", h)
            key = ("lane", self.ids[v], self.lane_ids[lid])
            if h < 0:
                now.add(key)
                self._update("min_clearance", "lane", 0.0)
            elif self._needs("lane", max(float(clearance_from_h(np.float64(h), min(e.axes))),
                                         self._moved_bound(key, [e]))):
                self._update("min_clearance", "lane",
                             self._exact_clearance(key, [e], curve_clearance(curve, e)))

    def lane_bounds(self, centers: np.ndarray, L: np.ndarray) -> np.ndarray:
        """(vehicles, lanes) lower bounds of hs_ik (4.19): min over the refined lane spans of
        the larger of two radius bounds of |L (x - c)| on the span, (a) its world-frame box's
        distance from the centre over the major semi-axis (|L v| >= |v| / a_max) and (b) the
        distance to the box of its hull in the vehicle's scaled frame. (a) is cheap; (b) is
        computed only where (a) is below the best (a, b) pair found so far, which gives the
        same minimum as (b) on every span (the spans left out cannot be below it)."""
        n = len(centers)
        gap = np.maximum(np.maximum(self.box_lo[None] - centers[:, None],
                                    centers[:, None] - self.box_hi[None]), 0.0)
        world = np.hypot(gap[..., 0], gap[..., 1]) / self.axes.max(axis=1)[:, None]  # (n, S)
        radius = np.empty((n, len(self.lane_ids)))
        rows = np.arange(n)
        for lane, (a, b) in enumerate(zip(self.hull_start, self.hull_stop, strict=True)):
            w = world[:, a:b]
            first = np.argmin(w, axis=1)
            best = np.maximum(w[rows, first], self._scaled_radius(L, centers, rows, a + first))
            v, sp = np.nonzero(w < best[:, None])
            if len(v):
                r = np.maximum(w[v, sp], self._scaled_radius(L, centers, v, a + sp))
                np.minimum.at(best, v, r)
            radius[:, lane] = best
        return h_from_radius(radius)

    def _scaled_radius(self, L: np.ndarray, centers: np.ndarray, v: np.ndarray,
                       spans: np.ndarray) -> np.ndarray:
        """Distance from the origin to the box of span spans[i]'s hull in vehicle v[i]'s
        scaled frame, per i."""
        q = np.einsum("nij,nkj->nki", L[v], self.hulls[spans] - centers[v, None])
        return _box_radius(q)

    def _candidates(self, kind: str, hb: np.ndarray, cb: np.ndarray,
                    apart: np.ndarray) -> Iterator[int]:
        """The pairs that need the exact calls, tightest clearance bound first. A pair is
        skipped when it cannot touch (`apart`) and neither bound is below the current minimum
        of its class; the test is made once for all pairs with the minima at the start of the
        step, then again before each exact call with the minima as they have fallen."""
        if not self.broad_phase:
            self.exact_calls += len(hb)
            yield from range(len(hb))
            return
        h_min, c_min = self.barrier_min[kind], self.min_clearance[kind]
        maybe = np.arange(len(hb)) if h_min is None or c_min is None else \
            np.flatnonzero(~(apart & (hb >= h_min) & (cb >= c_min)))
        self.skipped += len(hb) - len(maybe)
        for k in maybe[np.argsort(cb[maybe], kind="stable")].tolist():
            h_min, c_min = self.barrier_min[kind], self.min_clearance[kind]
            if apart[k] and h_min is not None and c_min is not None and hb[k] >= h_min \
                    and cb[k] >= c_min:
                self.skipped += 1
                continue
            self.exact_calls += 1
            yield k

    def _pair(self, t: float, kind: str, a: int, b: int, e1: Ellipse, e2: Ellipse,
              now: set[tuple[str, int, int]]) -> None:
        h12 = pair_barrier(np.r_[e1.center, e1.angle], e1.axes, np.r_[e2.center, e2.angle],
                           e2.axes).h
        h21 = pair_barrier(np.r_[e2.center, e2.angle], e2.axes, np.r_[e1.center, e1.angle],
                           e1.axes).h
        self._update("barrier_min", kind, min(h12, h21))
        inside = e2.barrier(e1.center) < 0 or e1.barrier(e2.center) < 0
        if h12 < 0 or h21 < 0 or inside:  # exact overlap test (see `overlap`)
            now.add((kind, a, b))
            self._update("min_clearance", kind, min(clearance(e1, e2), 0.0))
            return
        bound = max(float(clearance_from_h(np.float64(h12), min(e1.axes))),
                    float(clearance_from_h(np.float64(h21), min(e2.axes))),
                    self._moved_bound((kind, a, b), [e1, e2]))
        if self._needs(kind, bound):
            self._update("min_clearance", kind,
                         self._exact_clearance((kind, a, b), [e1, e2], clearance(e1, e2)))

    def _needs(self, kind: str, bound: float) -> bool:
        """The exact clearance is computed unless its lower bound is >= the current minimum
        (the brute force always computes it)."""
        cur = self.min_clearance[kind]
        return not self.broad_phase or cur is None or bound < cur

    def _update(self, table: str, kind: str, value: float) -> None:
        d = getattr(self, table)
        d[kind] = value if d[kind] is None else min(d[kind], value)

    def summary(self) -> dict[str, Any]:
        """{violations, violation_steps, min_clearance_m, min_clearance_by_class, barrier_min,
        events}; None where a class is absent."""
        vals = [v for v in self.min_clearance.values() if v is not None]
        return {"violations": self.violations, "violation_steps": self.violation_steps,
                "min_clearance_m": min(vals) if vals else None,
                "min_clearance_by_class": dict(self.min_clearance),
                "barrier_min": dict(self.barrier_min), "events": list(self.events),
                "exact_calls": self.exact_calls, "broad_phase_skipped": self.skipped}
