"""Re-initialising a restarted agent's path variable (docs/faults.md, "Restarted agent").

A restarted agent has lost its gamma. Two pure rules:
- `closest_gamma`: the closest point of its own path of finite length to where it is now
  (path following: it continues from where it stands instead of driving back to gamma0);
- `consensus_gamma`: the mean of its neighbours' last gammas, each advanced by its gamma_dot to
  now (coordinated controllers: it rejoins the consensus instead of starting from gamma0).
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


def consensus_gamma(neighbours: Iterable[Any], t: float) -> float | None:
    """Mean of gamma_j + gamma_dot_j (t - t_j) over neighbours (objects with .gamma,
    .gamma_dot, .t); None without neighbours."""
    vals = [float(n.gamma) + float(n.gamma_dot) * max(0.0, t - float(n.t)) for n in neighbours]
    return float(np.mean(vals)) if vals else None
