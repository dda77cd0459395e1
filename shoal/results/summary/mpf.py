"""summary.json keys of (cooperative) moving path following (thesis ch. 3;
docs/summary.md).

Per vehicle running an MPF controller ("nominal", "fosm", "fosm-do"): steady MPF error,
chattering, effort, DO error, override and target-fixed time. Top level: the coordination
error of the MPF vehicles and the per-link counters of every agent. "After the transient" is
the steady window of shoal.results.summary (t >= run.steady_fraction * sim_time_s). The metrics
themselves are in shoal.results.mpf_metrics.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.controllers import MPF_CONTROLLERS
from shoal.results.mpf_metrics import (
    chattering,
    control_effort,
    coordination_error_max,
    disturbance_estimate_error,
    steady_error,
)
from shoal.results.summary.data import RunData


def mpf_vehicle_ids(d: RunData) -> list[int]:
    """Vehicles whose controller is an MPF one and that left a series with `mpf_error`."""
    return [int(v["id"]) for v in d.scenario["vehicles"]
            if v.get("controller") in MPF_CONTROLLERS
            and "v_mpf_error" in d.agent_series(int(v["id"]))]


def steady_t0(d: RunData) -> float:
    return d.scenario["run"]["steady_fraction"] * float(d.world.get("sim_time_s", 0.0))


def _flag_time(t: np.ndarray, flag: np.ndarray) -> float:
    """Seconds a 0/1 flag sampled at the control ticks was on (each sample holds for one tick)."""
    dt = np.diff(t, append=t[-1] + (t[-1] - t[-2] if len(t) > 1 else 0.0))
    return float(np.sum(dt * (np.asarray(flag) > 0.5)))


def vehicle_metrics(s: dict[str, np.ndarray], t0: float, current: np.ndarray,
                    observer: bool) -> dict[str, Any]:
    """Issue 7 metrics of one vehicle's agent series (see docs/summary.md)."""
    t = np.asarray(s["t"], float)
    mean, peak = steady_error(t, s["v_mpf_error"], t0)
    w = np.column_stack([s["v_w_x"], s["v_w_y"]])
    u = np.asarray(s["u"], float)
    dist = None
    if observer:
        d_hat = np.column_stack([s["v_d_hat_x"], s["v_d_hat_y"]])
        dist = disturbance_estimate_error(t, d_hat, current, t0)
    return {"mpf_error_steady_mean": mean, "mpf_error_steady_max": peak,
            "chattering": {"v": chattering(t, u[:, 0], t0),
                           "omega": chattering(t, u[:, 1], t0),
                           "w": chattering(t, w, t0)},
            "effort": control_effort(t, u, t0),
            "disturbance_estimate_error": dist,
            "override_time_s": _flag_time(t, s["v_override"]),
            "target_fixed_time_s": _flag_time(t, s["v_target_fixed"])}


def mpf_vehicles(d: RunData) -> dict[str, Any]:
    ids = mpf_vehicle_ids(d)
    if not ids:
        return {}
    t0 = steady_t0(d)
    current = np.asarray(d.scenario["world"]["current"], float)
    ctrl = {int(v["id"]): v.get("controller") for v in d.scenario["vehicles"]}
    rows = [{"id": i, **vehicle_metrics(d.agent_series(i), t0, current, ctrl[i] == "fosm-do")}
            for i in ids]
    return {"vehicles": rows}


def coordination(d: RunData) -> dict[str, Any]:
    ids = mpf_vehicle_ids(d)
    if not ids:
        return {}
    if len(ids) < 2:
        return {"coordination_error_max": None}
    series = [d.agent_series(i) for i in ids]
    # Lockstep agents step on the same control ticks; compare gammas on the common ticks.
    ticks = [np.round(np.asarray(s["t"], float), 6) for s in series]
    common = ticks[0]
    for tk in ticks[1:]:
        common = np.intersect1d(common, tk)
    gammas = np.column_stack([np.asarray(s["gamma"], float)[np.isin(tk, common)]
                              for s, tk in zip(series, ticks, strict=True)])
    return {"coordination_error_max": coordination_error_max(common, gammas, steady_t0(d))}


def links(d: RunData) -> dict[str, Any]:
    out: dict[str, dict[str, int]] = {}
    for name in sorted(d.stats):
        for link, c in (d.stats[name].get("links") or {}).items():
            out[link] = {k: int(c.get(k, 0)) for k in ("sent", "delivered", "dropped")}
    return {"links": out}
