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
   obstacle; the detours of obstacles the curve still enters are pushed out by 25 % (an
   obstacle entered by another's detour gets its own detour) until clear (at most `max_rounds`),
   then the pass sides of the first four obstacles are flipped in turn. Failing all that, the
   plan with the largest worst-case barrier is returned with `clear = False`. Obstacles that
   already contain the start are left to the safety filter (4.5), which keeps the vessel safe
   whatever the planner does.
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
    # obstacles containing the start or goal cannot be avoided here: left to the safety filter
    avoidable = [e for e in grown if e.barrier(start) > 0 and e.barrier(goal) > 0]
    straight_path = _spline(start, goal, d, n, [], np.ones(0), np.ones(0))
    first = [id(e) for e in avoidable if _enters(straight, e)]
    best: tuple[float, Plan] | None = None
    for flips in range(2 ** min(len(first), 4)):  # pass sides: default first, then flipped
        flip = {oid: bool(flips >> k & 1) for k, oid in enumerate(first[:4])}
        scales = {oid: 1.15 for oid in first}  # 15 % beyond the inflated extent to start with
        for _ in range(max_rounds + 1):
            blocking = sorted((e for e in avoidable if id(e) in scales),
                              key=lambda e: float((e.center - start) @ d))
            path = straight_path if not blocking else _spline(
                start, goal, d, n, blocking, np.array([scales[id(e)] for e in blocking]),
                np.array([-1.0 if flip.get(id(e), False) else 1.0 for e in blocking]))
            curve = SplineCurve(path.spline)
            values = [curve.min_quadratic(e.H, e.center)[0] for e in avoidable]
            worst = min(values, default=0.0)
            if best is None or worst > best[0]:
                best = (worst, Plan(path, worst >= 0, len(blocking)))
            if worst >= 0:
                return best[1]
            for e, v in zip(avoidable, values, strict=True):
                if v < 0:  # push out; a detour entering another obstacle adds its detour
                    scales[id(e)] = scales[id(e)] * 1.25 if id(e) in scales else 1.15
    assert best is not None
    return best[1]


def _enters(curve: SplineCurve, e: Ellipse) -> bool:
    return curve.min_quadratic(e.H, e.center)[0] < 0


def _spline(start: np.ndarray, goal: np.ndarray, d: np.ndarray, n: np.ndarray,
            blocking: list[Ellipse], scale: np.ndarray, flip: np.ndarray) -> BSplinePath:
    pts = [start]
    for e, s, f in zip(blocking, scale, flip, strict=True):
        off = float((e.center - start) @ n)
        side = (-1.0 if off > 0 else 1.0) * f  # by default, the side away from the centre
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
