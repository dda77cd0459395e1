"""summary.json sections of safety-critical navigation (thesis 4.1-4.2): `safety` and `goals`.
Keys: docs/summary.md."""

from __future__ import annotations

from typing import Any

import numpy as np

from shoal.results.summary.data import RunData, num

CLASSES = ("vehicle", "lane", "obstacle")


def safety(d: RunData) -> dict[str, Any]:
    """World's exact check (violations, min clearance) and the controllers' barrier minima."""
    world = d.world.get("safety") or {}
    barrier: dict[str, float | None] = {}
    for cls in CLASSES:
        mins = [float(np.nanmin(s[f"v_barrier_min_{cls}"]))
                for s in (d.agent_series(v["id"]) for v in d.scenario["vehicles"])
                if len(s.get(f"v_barrier_min_{cls}", ()))]
        barrier[cls] = min(mins) if mins else None
    return {"safety": {"violations": world.get("violations"),
                       "min_clearance_m": num(world.get("min_clearance_m")),
                       "check_lag_max_s": num(world.get("check_lag_max_s")),
                       "barrier_min": barrier,
                       "sampled_margins": sampled_margins(d.scenario)}}


def sampled_margins(scenario: dict[str, Any]) -> dict[str, Any]:
    """The margins the controllers derive at start-up (docs/safety.md "Sampled-data margins")
    and the scenario terms their bound takes as 0 or exact (`unmodelled`)."""
    from shoal.control.sampled_margin import margins_for_scenario

    try:
        m = margins_for_scenario(scenario)
    except (ValueError, KeyError) as exc:
        return {"error": str(exc)}
    return {"period_s": m.period, "obstacle": m.obstacle, "lane": m.lane, "vehicle": m.vehicle,
            "cpf_inner": m.cpf_inner, "cpf_outer": m.cpf_outer, "l2": m.l2,
            "unmodelled": m.unmodelled}


def _goal_total(vehicle: dict[str, Any]) -> int:
    goals = vehicle.get("goals")
    return len(goals) if isinstance(goals, list) else 1  # clf_cbf: the path's exit


def goals(d: RunData) -> dict[str, Any]:
    """Goals (or path exits) reached, from the controllers' `goals_reached` count."""
    reached, total, times = 0, 0, {}
    for v in d.scenario["vehicles"]:
        s = d.agent_series(v["id"])
        if not len(s.get("v_goals_reached", ())):
            continue
        count, t = np.nan_to_num(s["v_goals_reached"]).astype(int), s["t"]
        total += _goal_total(v)
        reached += int(count[-1])
        times[str(v["id"])] = [float(t[np.argmax(count >= n)]) for n in range(1, count[-1] + 1)]
    if not times:
        return {"goals": None}
    return {"goals": {"reached": reached, "total": total, "times_s": times}}
