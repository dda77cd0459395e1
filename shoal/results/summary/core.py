"""The summary keys every run has: run facts, timing and deadlines, per-vehicle path error,
message counts and QP statistics (docs/summary.md)."""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np

from shoal.results.summary.data import RunData, num
from shoal.results.summary.faults import launcher_wait_timeouts


def basic(d: RunData) -> dict[str, Any]:
    w = d.world
    sim = float(w.get("sim_time_s", 0.0))
    loop = float(w.get("loop_wall_s", 0.0))
    return {
        "scenario": d.scenario["name"],
        "seed": d.scenario["run"]["seed"],
        "mode": d.scenario["run"]["mode"],
        "sim_time_s": sim,
        "wall_time_s": None if d.wall_time_s is None else round(d.wall_time_s, 3),
        "speed_ratio": round(sim / loop, 2) if loop > 0 else None,
        "processes": d.processes,
        "min_separation_m": num(w.get("min_separation_m")),
        "failsafe": {"events": w.get("failsafe_events", 0),
                     "ticks": w.get("failsafe_ticks", {})},
    }


def timing(d: RunData) -> dict[str, Any]:
    """Deadlines and bounded waits: what the world's loop and every process counted."""
    waits = {name: dict(st.get("wait_timeouts", {})) for name, st in sorted(d.stats.items())}
    waits["launcher"] = {**waits.get("launcher", {}), **launcher_wait_timeouts(d)}
    deadline = d.world.get("deadline")
    if deadline is not None:  # the world and the agents (shoal/runtime/sched.py)
        deadline = {**deadline, "fifo_priority": {
            name: st.get("fifo_priority") for name, st in sorted(d.stats.items())
            if name == "world" or name.startswith("agent")}}
    rss = {name: st["max_rss_mb"] for name, st in sorted(d.stats.items()) if "max_rss_mb" in st}
    return {"lockstep": {"wait_timeouts": {k: v for k, v in waits.items() if v},
                         "wait_timeouts_total": sum(sum(v.values()) for v in waits.values())},
            "deadline": deadline,
            "memory": {"max_rss_mb": rss,
                       "agent_max_rss_mb": max((v for k, v in rss.items()
                                                if k.startswith("agent")), default=None)}}


def vehicles(d: RunData) -> dict[str, Any]:
    out = []
    for v in d.scenario["vehicles"]:
        s = d.agent_series(v["id"])
        row: dict[str, Any] = {"id": v["id"], "path_error_final": None,
                               "path_error_steady_mean": None, "path_error_max": None}
        if "v_path_error" in s and len(s["v_path_error"]):
            e, t = s["v_path_error"], s["t"]
            steady = d.steady_mask(t)
            row.update(path_error_final=num(e[-1]), path_error_max=num(np.nanmax(e)),
                       path_error_steady_mean=num(np.nanmean(e[steady])) if steady.any()
                       else None)
        out.append(row)
    return {"vehicles": out}


def messages(d: RunData) -> dict[str, Any]:
    totals = {"published": 0, "received": 0, "malformed_dropped": 0, "recorded": 0}
    by_class: dict[str, dict[str, int]] = {k: defaultdict(int) for k in
                                           ("published", "received", "malformed_dropped")}
    for name, st in d.stats.items():
        totals["recorded"] += int(st.get("recorded", 0))
        for k in ("published", "received", "malformed_dropped"):
            if name == "recorder" and k != "published":
                continue  # the recorder sees everything; its reads are 'recorded'
            for cls, n in st.get(k, {}).items():
                by_class[k][cls] += n
                totals[k] += n
    return {"messages": {**totals, "by_class": {k: dict(v) for k, v in by_class.items()}}}


def qp(d: RunData) -> dict[str, Any]:
    statuses, times, fallbacks = [], [], 0
    for v in d.scenario["vehicles"]:
        s = d.agent_series(v["id"])
        if "qp_status" not in s:
            continue
        st = s["qp_status"]
        mask = (st != "") & (st != "bypass")
        statuses.extend(st[mask].tolist())
        times.extend(s["qp_solve_us"][mask & np.isfinite(s["qp_solve_us"])].tolist())
        fallbacks += int(np.nansum(s.get("fallback", np.zeros(0))))
    t = np.asarray(times)
    return {"qp": {"solves": len(statuses),
                   "infeasible": sum(1 for x in statuses if x == "infeasible"),
                   "fallbacks": fallbacks,
                   "p50_us": num(np.percentile(t, 50)) if t.size else 0.0,
                   "p99_us": num(np.percentile(t, 99)) if t.size else 0.0}}
