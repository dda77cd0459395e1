"""Re-initialising a restarted agent's path variable (docs/faults.md, "Restarted agent").

A restarted agent has lost its gamma. The pure rules:
- `closest_gamma`: the closest point of its own path of finite length to where it is now
  (path following: it continues from where it stands instead of driving back to gamma0);
- `consensus_gamma`: the mean of its neighbours' last gammas, each advanced by its gamma_dot to
  now (coordinated controllers: it rejoins the consensus instead of starting from gamma0);
- `separated_gamma`: for CPF, the gamma closest to that consensus whose virtual point keeps the
  safety distance from every neighbour's virtual point, so the outer barrier (4.28) holds from
  the first step (the consensus alone put a restarted vehicle's virtual point 0.13 m from a
  neighbour's at a crossing: at equal gammas every virtual point is at the crossing);
- `route_goal_index`: for a goal-seeking controller (the vessel safety filter), the goal it was
  heading to, read from where it stands on its route start -> goal_0 -> goal_1 ... (its planned
  B-spline runs to one goal only, so the closest point of that path would send a vessel that had
  passed goal_0 back to it).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np


def closest_gamma(path: Any, position: np.ndarray, length: float, samples: int = 2000) -> float:
    """argmin_gamma |p_d(gamma) - position| over [0, length] (sampled, then refined)."""
    grid = np.linspace(0.0, length, samples)
    pts = np.array([path.point(g) for g in grid])
    i = int(np.argmin(((pts - np.asarray(position[:2], float)) ** 2).sum(axis=1)))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, samples - 1)]
    fine = np.linspace(lo, hi, 50)
    d = [float(((path.point(g) - position[:2]) ** 2).sum()) for g in fine]
    return float(fine[int(np.argmin(d))])


def separated_gamma(path: Any, target: float, others: list[np.ndarray], distance: float,
                    length: float = np.inf, per_metre: int = 100,
                    radii: list[float] | None = None) -> float | None:
    """The gamma closest to `target` with |p_d(gamma) - x_j| >= distance + r_j for every x_j of
    `others` (r_j from `radii`, default 0: x_j is known within r_j); None when none of the
    candidates keeps them all (an infinite r_j: never).

    Candidates: `target` and a grid with `per_metre` points per unit of gamma over
    target +- (2 len(others) + 1) distance, clipped to [0, length]. Each is checked exactly,
    so a returned gamma keeps every distance. On a path parametrised by arc length (|grad p_d|
    = 1) a straight stretch loses at most an interval of length 2 distance to each disc, so the
    window holds a feasible candidate there; on a curved one it may not (then None)."""
    others = [np.asarray(x, float)[:2] for x in others]
    r = np.zeros(len(others)) if radii is None else np.asarray(radii, float)
    if not np.all(np.isfinite(r)):
        return None
    half = (2 * len(others) + 1) * (distance + float(r.max(initial=0.0)))
    lo, hi = max(0.0, target - half), min(length, target + half)
    grid = np.concatenate([[min(max(target, lo), hi)],
                           np.linspace(lo, hi, max(2, int(np.ceil((hi - lo) * per_metre)) + 1))])
    if not others:
        return float(grid[0])
    pts = np.array([path.point(g) for g in grid])
    gap = np.min([np.hypot(*(pts - x).T) - rj for x, rj in zip(others, r, strict=True)],
                 axis=0)
    ok = np.flatnonzero(gap >= distance)
    if not ok.size:
        return None
    return float(grid[ok[np.argmin(np.abs(grid[ok] - target))]])


def consensus_gamma(neighbours: Iterable[Any], t: float) -> float | None:
    """Mean of gamma_j + gamma_dot_j (t - t_j) over neighbours (objects with .gamma,
    .gamma_dot, .t); None without neighbours."""
    vals = [float(n.gamma) + float(n.gamma_dot) * max(0.0, t - float(n.t)) for n in neighbours]
    return float(np.mean(vals)) if vals else None


def route_goal_index(route: np.ndarray, position: np.ndarray) -> int:
    """k such that the segment route[k] -> route[k + 1] is the one nearest to `position`
    (the first on a tie): the index of the goal being headed to when route = [start, goal_0,
    goal_1, ...]. Exact point-to-segment distances (a clipped projection per segment)."""
    route, p = np.asarray(route, float)[:, :2], np.asarray(position, float)[:2]
    a, d = route[:-1], np.diff(route, axis=0)
    length2 = np.maximum((d ** 2).sum(axis=1), 1e-300)
    s = np.clip(((p - a) * d).sum(axis=1) / length2, 0.0, 1.0)
    gap = np.hypot(*(a + s[:, None] * d - p).T)
    return int(np.argmin(gap))
