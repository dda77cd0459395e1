"""summary.json keys of safe cooperative path following (thesis sec. 4.3; docs/summary.md).

Present only when some vehicle runs the "cpf" controller. Read from world.npz (vehicle
positions at the control ticks), agent-<id>.npz (gamma, gamma_dot) and the supervisor's and
agents' stats; the analysis itself is in shoal.results.deadlock.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from shoal.defaults import setting
from shoal.geometry.paths import Path, path_from_table
from shoal.results.deadlock import crossing_order, detect_deadlock

if TYPE_CHECKING:
    from shoal.results.summary.data import RunData


def _cpf_vehicles(d: RunData) -> list[dict[str, Any]]:
    name = (d.scenario.get("controller") or {}).get("name")
    return [v for v in d.scenario["vehicles"]
            if (v.get("controller") or name) == "cpf" and "path" in v]


def crossing_point(paths: list[Path]) -> np.ndarray:
    """Least-squares common point of the path tangent lines at gamma = 0 (the crossing)."""
    rows, rhs = [], []
    for p in paths:
        t = p.tangent(0.0) / np.hypot(*p.tangent(0.0))
        nrm = np.array([-t[1], t[0]])  # nrm . x = nrm . p(0) on the line
        rows.append(nrm)
        rhs.append(float(nrm @ p.point(0.0)))
    return np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0]


def _min_pair_distance(xy: dict[int, np.ndarray]) -> float | None:
    """Smallest distance between two rows of the same tick; NaN rows (no record) are left out."""
    ids = sorted(xy)
    best = np.inf
    for a, i in enumerate(ids):
        for j in ids[a + 1:]:
            d = np.hypot(*(xy[i] - xy[j]).T)
            d = d[np.isfinite(d)]
            if d.size:
                best = min(best, float(d.min()))
    return best if np.isfinite(best) else None


def recorded(t: np.ndarray, t_rec: np.ndarray, dt: float) -> np.ndarray:
    """Which ticks t have a record within half a period in t_rec (sorted): a killed agent's
    series is lost with it, and interpolating across the gap would invent a virtual point."""
    if t_rec.size == 0:
        return np.zeros(t.shape, bool)
    k = np.searchsorted(t_rec, t)
    before = np.abs(t - t_rec[np.clip(k - 1, 0, t_rec.size - 1)])
    after = np.abs(t_rec[np.clip(k, 0, t_rec.size - 1)] - t)
    return np.minimum(before, after) <= 0.5 * dt + 1e-9


def cpf(d: RunData) -> dict[str, Any]:
    vehicles = _cpf_vehicles(d)
    if not vehicles:
        return {}
    world = d.series.get("world", {})
    t = np.asarray(world.get("t", np.zeros(0)), float)
    order = list(d.world.get("vehicle_ids", [v["id"] for v in d.scenario["vehicles"]]))
    paths = {int(v["id"]): path_from_table(v["path"], "path") for v in vehicles}
    ids = [i for i in paths if d.agent_series(i).get("t") is not None and i in order]
    pos, speed, gamma, virtual = {}, {}, {}, {}
    dt = 1.0 / float(d.scenario["run"]["control_rate"])
    for i in ids:
        s = d.agent_series(i)
        k = order.index(i)
        pos[i] = np.asarray(world["pose"], float)[:, 3 * k:3 * k + 2]
        speed[i] = np.interp(t, s["t"], s["gamma_dot"])
        gamma[i] = np.interp(t, s["t"], s["gamma"])
        virtual[i] = np.array([paths[i].point(g) for g in gamma[i]]).reshape(-1, 2)
        virtual[i][~recorded(t, np.asarray(s["t"], float), dt)] = np.nan
    v_d = float((d.scenario.get("controller") or {}).get("v_d", 2.0))
    dead = detect_deadlock(t, speed, v_d, pos, gamma, {i: paths[i].length for i in ids})
    centre = crossing_point([paths[i] for i in ids]) if ids else np.zeros(2)
    cross = crossing_order(t, pos, centre, {i: paths[i].tangent(0.0) for i in ids})
    final = [float(g[-1]) for g in gamma.values() if len(g)]
    changes = d.stats.get("supervisor", {}).get("priority_changes", [])
    lost = {i: d.stats.get(f"agent-{i}", {}).get("supervisor_lost_s") for i in ids}
    lost = {str(i): v for i, v in lost.items() if v is not None}
    return {
        "crossing": {"order": cross["order"], "times_s": cross["times_s"],
                     "point": [float(c) for c in centre]},
        "deadlock": {"detected": dead["detected"], "time_s": dead["time_s"],
                     "positions": {str(i): p for i, p in dead["positions"].items()}},
        "safety_distance_m": float(setting(d.scenario, "cpf.safety_distance")),
        "min_vehicle_distance_m": _min_pair_distance(pos) if t.size else None,
        "min_virtual_point_distance_m": _min_pair_distance(virtual) if t.size else None,
        "final_consensus_error": (max(final) - min(final)) if final else None,
        "priority_changes": {"count": len(changes), "times_s": [float(c["t"]) for c in changes]},
        "supervisor_lost": {"lost": bool(lost), "agents": lost},
    }
