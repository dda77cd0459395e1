"""Deadlock detection and crossing order from time series (thesis sec. 4.3.5).

Pure functions on numpy arrays; the summary code reads the recording and calls them.

Deadlock: among the vehicles that have not reached their path end (gamma_i >= path length), at
least two (or the whole fleet, if smaller), every one's path speed |gamma_dot_i| is below
`ratio` * v_d (5 %) for more than `min_duration_s` (2 s); or, when gamma is given, every such
vehicle's mean path speed over such a window, |gamma_i(t) - gamma_i(t - T)| / T with
T > `min_duration_s`, is below `ratio` * v_d: a fleet whose rates chatter (fallbacks alternating
forward and back) but that gets nowhere, so that nobody passes the crossing, is stalled as well
although its path speeds are not small. Vehicles past their path end are left out, so the rest
of a fleet stuck behind the crossing after some have passed is a deadlock too.

Crossing order: vehicle i has passed the crossing point c at the first time its along-path
coordinate (x_i(t) - c) . d_i changes from negative to non-negative, d_i its direction of
travel (linear interpolation between samples).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

DEADLOCK_SPEED_RATIO = 0.05  # of v_d (docs/cpf.md)
DEADLOCK_MIN_DURATION_S = 2.0  # s (docs/cpf.md)


def detect_deadlock(t: np.ndarray, path_speed: Mapping[int, np.ndarray], v_d: float,
                    positions: Mapping[int, np.ndarray] | None = None,
                    gamma: Mapping[int, np.ndarray] | None = None,
                    path_length: Mapping[int, float] | None = None,
                    ratio: float = DEADLOCK_SPEED_RATIO,
                    min_duration_s: float = DEADLOCK_MIN_DURATION_S) -> dict[str, Any]:
    """First deadlock in the series, sampled at common times `t` (shape (T,)): a stall of the
    path speeds, or (with `gamma`) of the net progress along the paths (module docstring).

    `path_speed[i]` (T,) are the gamma_dot_i; `positions[i]` (T, 2) the vehicle positions;
    `gamma[i]` (T,) and `path_length[i]` tell when vehicle i has reached its path end (if not
    given, no vehicle ever does). Returns {"detected": bool, "time_s": onset of the stall
    (None if none), "detected_at_s": onset + the time it had to last, "positions": {id: [x, y]}
    at the onset}.
    """
    t = np.asarray(t, float)
    ids = sorted(path_speed)
    none = {"detected": False, "time_s": None, "detected_at_s": None, "positions": {}}
    if not ids or t.size == 0:
        return none
    ended = {i: np.zeros(t.size, bool) for i in ids}  # vehicle i has reached its path end
    if gamma is not None and path_length is not None:
        for i in ids:
            if i in gamma and i in path_length:
                ended[i] = np.maximum.accumulate(np.asarray(gamma[i], float) >= path_length[i])
    left = np.sum([~ended[i] for i in ids], axis=0)
    enough = left >= min(2, len(ids))  # a stall needs two vehicles still on their paths
    slow = enough.copy()
    for i in ids:
        slow &= (np.abs(np.asarray(path_speed[i], float)) < ratio * abs(v_d)) | ended[i]
    onset, found = None, None
    start = None
    for k in range(t.size):
        if not slow[k]:
            start = None
            continue
        if start is None:
            start = k
        if t[k] - t[start] > min_duration_s:
            onset, found = start, k
            break
    if gamma is not None and all(i in gamma for i in ids):
        # the shortest window (s, k] longer than min_duration_s ending at each sample k
        s = np.searchsorted(t, t - min_duration_s, side="left") - 1
        ok = s >= 0
        k_idx = np.nonzero(ok)[0]
        if k_idx.size:
            s = s[ok]
            span = t[k_idx] - t[s]
            stuck = enough[k_idx].copy()
            for i in ids:
                g = np.asarray(gamma[i], float)
                stuck &= (np.abs(g[k_idx] - g[s]) < ratio * abs(v_d) * span) | ended[i][k_idx]
            hit = np.nonzero(stuck)[0]
            if hit.size and (found is None or k_idx[hit[0]] < found):
                onset, found = int(s[hit[0]]), int(k_idx[hit[0]])
    if found is None:
        return none
    where = {}
    if positions is not None:
        where = {i: [float(v) for v in np.asarray(positions[i], float)[onset, :2]]
                 for i in ids if i in positions}
    return {"detected": True, "time_s": float(t[onset]), "detected_at_s": float(t[found]),
            "positions": where}


def crossing_order(t: np.ndarray, trajectories: Mapping[int, np.ndarray],
                   point: np.ndarray,
                   directions: Mapping[int, np.ndarray] | None = None) -> dict[str, list]:
    """Ids in the order their trajectories (T, 2) passed `point`, with the times.

    `directions[i]` is vehicle i's direction of travel at the crossing (its path tangent); when
    not given, the direction from its first to its last sample. Vehicles that never pass are
    left out. Returns {"order": [ids], "times_s": [s]}, sorted by time (ties by id).
    """
    t = np.asarray(t, float)
    c = np.asarray(point, float)
    passed: list[tuple[float, int]] = []
    for i, traj in trajectories.items():
        traj = np.asarray(traj, float)[:, :2]
        d = np.asarray(directions[i], float) if directions and i in directions \
            else traj[-1] - traj[0]
        norm = float(np.hypot(*d))
        if norm == 0:
            continue
        s = (traj - c) @ (d / norm)
        idx = np.nonzero((s[:-1] < 0) & (s[1:] >= 0))[0]
        if idx.size == 0:
            continue
        k = int(idx[0])
        frac = -s[k] / (s[k + 1] - s[k])
        passed.append((float(t[k] + frac * (t[k + 1] - t[k])), int(i)))
    passed.sort()
    return {"order": [i for _, i in passed], "times_s": [tt for tt, _ in passed]}
