"""RUN_DIR/summary.json from the stats and series files the processes leave behind.

Every key is documented in docs/summary.md. Sections are small functions of a RunData, so a
feature adds its keys by adding a function to SECTIONS.
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from shoal.node import json_default


@dataclass
class RunData:
    run_dir: Path
    scenario: dict[str, Any]
    processes: list[dict[str, Any]]  # the launcher's records ([] without one: compose)
    wall_time_s: float | None  # the launcher's wall time (None without one)
    stats: dict[str, dict[str, Any]] = field(default_factory=dict)  # name -> stats json
    series: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)  # name -> arrays

    @classmethod
    def load(cls, run_dir: Path, scenario: dict[str, Any], processes: list[dict[str, Any]],
             wall_time_s: float | None) -> RunData:
        data = cls(run_dir, scenario, processes, wall_time_s)
        for f in sorted((run_dir / "stats").glob("*.json")):
            data.stats[f.stem] = json.loads(f.read_text())
        for f in sorted((run_dir / "series").glob("*.npz")):
            with np.load(f) as z:
                data.series[f.stem] = {k: z[k] for k in z.files}
        merge_incarnations(data.series)  # restarted processes (docs/faults.md)
        return data

    @property
    def world(self) -> dict[str, Any]:
        return self.stats.get("world", {})

    def agent_series(self, vid: int) -> dict[str, np.ndarray]:
        return self.series.get(f"agent-{vid}", {})

    def steady_mask(self, t: np.ndarray) -> np.ndarray:
        frac = self.scenario["run"]["steady_fraction"]
        return t >= frac * float(self.world.get("sim_time_s", t[-1] if len(t) else 0.0))


def _num(x: Any) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if np.isfinite(x) else None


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
        "min_separation_m": _num(w.get("min_separation_m")),
        "failsafe": {"events": w.get("failsafe_events", 0),
                     "ticks": w.get("failsafe_ticks", {})},
    }


def timing(d: RunData) -> dict[str, Any]:
    """Deadlines and bounded waits: what the world's loop and every process counted."""
    waits = {name: dict(st.get("wait_timeouts", {})) for name, st in sorted(d.stats.items())}
    waits["launcher"] = {**waits.get("launcher", {}), **launcher_wait_timeouts(d)}
    deadline = d.world.get("deadline")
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
            row.update(path_error_final=_num(e[-1]), path_error_max=_num(np.nanmax(e)),
                       path_error_steady_mean=_num(np.nanmean(e[steady])) if steady.any()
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
                   "p50_us": _num(np.percentile(t, 50)) if t.size else 0.0,
                   "p99_us": _num(np.percentile(t, 99)) if t.size else 0.0}}


from shoal.summary_cpf import cpf  # noqa: E402  (issue 8)
from shoal.summary_faults import (  # noqa: E402  (issue 6)
    fault_summary,
    launcher_wait_timeouts,
    merge_incarnations,
)
from shoal.summary_mpf import coordination, links, mpf_vehicles  # noqa: E402  (issue 7)
from shoal.summary_safety import goals, safety  # noqa: E402  (issue 3)

SECTIONS: list[Callable[[RunData], dict[str, Any]]] = [basic, timing, vehicles, messages, qp, cpf,
                                                       mpf_vehicles, coordination, links,
                                                       fault_summary, safety, goals]


def build_summary(d: RunData) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for section in SECTIONS:
        part = section(d)
        if "vehicles" in part and "vehicles" in out:  # a section adds keys to vehicle rows
            rows = {r["id"]: r for r in out["vehicles"]}
            for r in part.pop("vehicles"):
                if r["id"] in rows:
                    rows[r["id"]].update(r)
                else:
                    out["vehicles"].append(r)
        out.update(part)
    return out


def write_summary(d: RunData) -> dict[str, Any]:
    summary = build_summary(d)
    (d.run_dir / "summary.json").write_text(json.dumps(summary, indent=2, default=json_default))
    return summary
