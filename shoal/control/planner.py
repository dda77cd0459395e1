"""B-spline motion planner for the vessel of sec. 4.1 (the thesis' `outer_loop` node).

The thesis states only that a new B-spline is generated on every obstacle or goal message.
Method chosen here (documented in docs/safety.md):
1. Control polygon: the straight leg from the start to the goal.
2. Every known obstacle ellipse, inflated by `margin` (scaled by 1 + margin/b, which contains
   the ellipse grown by `margin` in every direction), that the leg enters gets a three-point
   detour: before, beside and after the obstacle, on the side away from its centre, at its
   support distance along the leg and across it.
3. A clamped cubic B-spline (`BSplinePath`, arc-length gamma) is fitted on that polygon; the
   exact global spline-ellipse minimum (`SplineCurve.min_quadratic`, 4.19) checks each inflated
   obstacle, and the detours of obstacles the curve still enters are pushed out by 25 % until
   clear (at most `max_rounds`). Obstacles that already contain the start are left to the
   safety filter (4.5), which keeps the vessel safe whatever the planner does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shoal.geometry.ellipse import Ellipse
from shoal.geometry.lanes import SplineCurve
from shoal.geometry.paths import BSplinePath


@dataclass(frozen=True)
class Plan:
    path: BSplinePath
    clear: bool  # the curve stays outside every inflated obstacle that could be avoided
    detours: int


def inflate(e: Ellipse, margin: float) -> Ellipse:
    """Scaled ellipse containing every point within `margin` of `e` (support argument:
    sigma_scaled = (1 + m/b) sigma >= sigma + m because sigma >= b)."""
    return e.scaled(1.0 + margin / float(min(e.axes)))


def plan_path(start: np.ndarray, goal: np.ndarray, obstacles: list[Ellipse], margin: float,
              max_rounds: int = 12) -> Plan:
    """A C^2 B-spline from `start` to `goal` around the `obstacles` (method in module doc)."""
    start, goal = np.asarray(start, float)[:2], np.asarray(goal, float)[:2]
    leg = goal - start
    length = float(np.hypot(*leg))
    if length < 1e-6:
        raise ValueError("start and goal coincide")
    d = leg / length
    n = np.array([-d[1], d[0]])
    grown = [inflate(e, margin) for e in obstacles]
    straight = SplineCurve.from_control_points([start, goal], 1)
    blocking = []
    for e in grown:
        if e.barrier(start) <= 0 or e.barrier(goal) <= 0:
            continue  # cannot be avoided by a path from/to here: left to the safety filter
        if straight.min_quadratic(e.H, e.center)[0] < 0:
            blocking.append(e)
    blocking.sort(key=lambda e: float((e.center - start) @ d))
    scale = np.full(len(blocking), 1.15)  # 15 % beyond the inflated extent to start with
    path = _spline(start, goal, d, n, blocking, scale)
    for _ in range(max_rounds):
        curve = SplineCurve(path.spline)
        hit = [i for i, e in enumerate(blocking) if curve.min_quadratic(e.H, e.center)[0] < 0]
        if not hit:
            return Plan(path, True, len(blocking))
        scale[hit] *= 1.25
        path = _spline(start, goal, d, n, blocking, scale)
    return Plan(path, False, len(blocking))


def _spline(start: np.ndarray, goal: np.ndarray, d: np.ndarray, n: np.ndarray,
            blocking: list[Ellipse], scale: np.ndarray) -> BSplinePath:
    pts = [start]
    for e, s in zip(blocking, scale, strict=True):
        off = float((e.center - start) @ n)
        side = -1.0 if off > 0 else 1.0  # pass on the side away from the centre
        along = float((e.center - start) @ d)
        half_d = e.support(d) - e.center @ d  # support radius along the leg
        half_n = e.support(side * n) - side * (e.center @ n)
        width = s * (half_n + side * off) + 0.0  # from the leg to beyond the far edge
        base = start + along * d
        pts += [base - s * half_d * d + side * width * n, base + side * width * n,
                base + s * half_d * d + side * width * n]
    pts.append(goal)
    pts = _densify(np.array(pts))
    return BSplinePath(pts, degree=min(3, len(pts) - 1))


def _densify(pts: np.ndarray) -> np.ndarray:
    """Insert leg midpoints so that the cubic follows the polygon closely at the ends."""
    out = [pts[0]]
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        out += [0.5 * (a + b), b]
    return np.array(out)
