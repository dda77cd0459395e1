"""The world's independent safety check (issue 3): every physics step, the TRUE body ellipses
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
Broad phase (exact, not sampled): a pair whose centres are d apart has clearance >= d - a1 - a2
and h_12 >= ((d - a2) / a1)^2 / 2 - 1/2 (a = major semi-axis); a lane's span lies in the box of
its control points, so a centre r from every box gives clearance >= r - a and
hs >= (r / a)^2 / 2 - 1/2. When both bounds are already >= the current minima of the class, the
pair can neither overlap nor lower a minimum, and the exact calls (0.2-0.3 ms each) are skipped.
The exact clearance (about 0.5-3 ms) is only computed when a cheap lower bound from the barrier
value (the other set lies outside the ellipse scaled by sqrt(2h + 1)) is below the current
minimum.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from shoal.geometry.body import vehicle_body
from shoal.geometry.ellipse import Ellipse, box_corners, clearance, fit_to_box, pair_barrier
from shoal.geometry.lanes import SplineCurve, curve_clearance, lane_barrier, lanes_from_scenario
from simworld.perception import obstacles_from_scenario

MAX_EVENTS = 200


def _h_bound(r: float, a: float) -> float:
    """Lower bound of an ellipse barrier (4.3) with major semi-axis a at points r away."""
    return 0.5 * (r / a) ** 2 - 0.5 if r > a else -np.inf


def _span_boxes(curve: SplineCurve) -> tuple[np.ndarray, np.ndarray]:
    """Per knot span, the box of the control points that shape it (convex-hull property)."""
    c, k = np.asarray(curve.spline.c, float), curve.spline.k
    idx = [np.arange(m, m + k + 1) for m in range(len(c) - k)]
    return np.array([c[i].min(axis=0) for i in idx]), np.array([c[i].max(axis=0) for i in idx])


def _lower_bound(h: float, e: Ellipse) -> float:
    """Distance lower bound when the other set lies in {h_e >= h}: (sqrt(2h + 1) - 1) b_min."""
    return (np.sqrt(2 * h + 1) - 1) * float(min(e.axes)) if h > 0 else 0.0


class SafetyMonitor:
    def __init__(self, scenario: dict[str, Any]) -> None:
        vehicles = scenario["vehicles"]
        self.ids = [v["id"] for v in vehicles]
        self.bodies = [vehicle_body(v, scenario, f"vehicles[{i}]") for i, v in enumerate(vehicles)]
        self.obstacles = obstacles_from_scenario(scenario)
        self.ratio = float(scenario.get("safety", {}).get("obstacle_axis_ratio", 0.6))
        self.lanes = lanes_from_scenario(scenario)
        self.boxes = {lid: _span_boxes(c) for lid, c in self.lanes.items()}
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

    def obstacle_ellipses(self, obstacle_poses: np.ndarray | None) -> list[Ellipse]:
        if not self.obstacles:
            return []
        poses = np.zeros((0, 3)) if obstacle_poses is None else np.atleast_2d(obstacle_poses)
        return [fit_to_box(box_corners(p[:2], o.length, o.width, p[2]), self.ratio)
                for o, p in zip(self.obstacles, poses, strict=True)]

    def check(self, t: float, poses: np.ndarray, obstacle_poses: np.ndarray | None = None) -> None:
        poses = np.atleast_2d(np.asarray(poses, float))
        bodies = [b.ellipse(p) for b, p in zip(self.bodies, poses, strict=True)]
        now: set[tuple[str, int, int]] = set()
        n = len(bodies)
        for i in range(n):
            for j in range(i + 1, n):
                self._pair(t, "vehicle", self.ids[i], self.ids[j], bodies[i], bodies[j], now)
        for o, e in zip(self.obstacles, self.obstacle_ellipses(obstacle_poses), strict=True):
            for i in range(n):
                self._pair(t, "obstacle", self.ids[i], o.id, bodies[i], e, now)
        for lid, curve in self.lanes.items():
            lo, hi = self.boxes[lid]
            for i in range(n):
                e = bodies[i]
                r = float(np.min(np.hypot(*np.maximum(np.maximum(lo - e.center, e.center - hi),
                                                      0.0).T)))
                if self._far("lane", _h_bound(r, e.axes.max()), r - e.axes.max()):
                    continue
                h = lane_barrier(curve, np.r_[e.center, e.angle], e.axes).h
                self._update("barrier_min", "lane", h)
                if h < 0:
                    now.add(("lane", self.ids[i], lid))
                    self._update("min_clearance", "lane", 0.0)
                elif self._needs(("lane"), _lower_bound(h, e)):
                    self._update("min_clearance", "lane", curve_clearance(curve, e))
        for key in now - self._overlapping:
            self.violations += 1
            if len(self.events) < MAX_EVENTS:
                self.events.append({"t": float(t), "kind": key[0], "a": key[1], "b": key[2]})
        self.violation_steps += bool(now)
        self._overlapping = now

    def _pair(self, t: float, kind: str, a: int, b: int, e1: Ellipse, e2: Ellipse,
              now: set[tuple[str, int, int]]) -> None:
        d = float(np.hypot(*(e1.center - e2.center)))
        a1, a2 = float(e1.axes.max()), float(e2.axes.max())
        if self._far(kind, min(_h_bound(d - a2, a1), _h_bound(d - a1, a2)), d - a1 - a2):
            return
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
        bound = max(_lower_bound(h12, e1), _lower_bound(h21, e2))
        if self._needs(kind, bound):
            self._update("min_clearance", kind, clearance(e1, e2))

    def _far(self, kind: str, h_bound: float, clearance_bound: float) -> bool:
        """Broad phase: skip the exact calls when neither minimum of the class can drop."""
        h_min, c_min = self.barrier_min[kind], self.min_clearance[kind]
        far = h_min is not None and c_min is not None and h_bound >= h_min \
            and clearance_bound >= c_min
        self.skipped += far
        self.exact_calls += not far
        return far

    def _needs(self, kind: str, bound: float) -> bool:
        cur = self.min_clearance[kind]
        return cur is None or bound < cur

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
