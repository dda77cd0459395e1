"""Seeded fault campaigns (pure planning + result folding); `shoal faults` runs them.

Each run i (seed S + i) injects: a kill of one random agent at U(0.2, 0.4) of the duration,
restarted U(1, 3) s later; a kill of the supervisor at U(0.5, 0.7) of the duration (restarted
after restart.delay_s); and bursty loss (Gilbert-Elliott, 30 % long-run, mean burst 5 messages)
on all links for the whole run. Keys of campaign.json are documented in docs/faults.md.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

CAMPAIGN_KEYS = ("runs", "violations", "violations_unchecked_runs", "min_clearance_m",
                 "crashes_unexpected", "restarts", "rejoin_time_s_max", "deadlocks",
                 "malformed_dropped", "fallbacks", "goals_missed_runs",
                 "cpf_distance_violations", "cpf_min_vehicle_distance_m",
                 "cpf_min_virtual_point_distance_m", "cpf_deadlocks")


def plan_run(seed: int, vehicle_ids: list[int], duration: float) -> list[str]:
    """--fault tables of one campaign run."""
    rng = np.random.default_rng(seed)
    vid = int(rng.choice(vehicle_ids))
    t_kill = round(float(rng.uniform(0.2, 0.4)) * duration, 1)
    t_sup = round(float(rng.uniform(0.5, 0.7)) * duration, 1)
    delay = round(float(rng.uniform(1.0, 3.0)), 1)
    return [f'kind="kill", process="agent-{vid}", at={t_kill}, restart_after={delay}',
            f'kind="kill", process="supervisor", at={t_sup}',
            f'kind="loss", at=0, duration={duration}, links=["*"], '
            f'loss={{model="gilbert_elliott", rate=0.3, burst=5}}']


def run_result(run_dir: Path, exit_code: int | None, error: str = "") -> dict[str, Any]:
    """One run's row from its RUN_DIR (summary.json, world stats)."""
    row: dict[str, Any] = {"run_dir": str(run_dir), "exit_code": exit_code, "error": error}
    try:
        s = json.loads((run_dir / "summary.json").read_text())
        world = json.loads((run_dir / "stats" / "world.json").read_text())
    except (OSError, ValueError):
        s, world = {}, {}
    safety = world.get("safety") or {}
    dur = s.get("sim_time_s", 0.0)
    row.update(
        seed=s.get("seed"), sim_time_s=dur,
        violations=safety.get("violations"),
        min_clearance_m=safety.get("min_clearance_m"),
        min_separation_m=s.get("min_separation_m"),
        crash_unexpected=exit_code not in (0,),
        restarts=len(s.get("restarts", [])),
        rejoin_time_s=s.get("rejoin_time_s", []),
        deadlock=False,  # set by the caller, who knows the planned duration
        malformed_dropped=s.get("messages", {}).get("malformed_dropped", 0),
        faults=s.get("faults", {}).get("injected", []),
        coordination_error_max=s.get("coordination_error_max"),
        fallbacks=(s.get("qp") or {}).get("fallbacks"),
    )
    goals = s.get("goals") or {}
    row.update(goals_reached=goals.get("reached"), goals_total=goals.get("total"))
    cpf = s if "safety_distance_m" in s else {}  # the cpf keys of summary.json (docs/summary.md)
    row.update(cpf_safety_distance_m=cpf.get("safety_distance_m"),
               cpf_min_vehicle_distance_m=cpf.get("min_vehicle_distance_m"),
               cpf_min_virtual_point_distance_m=cpf.get("min_virtual_point_distance_m"),
               cpf_deadlock=(cpf.get("deadlock") or {}).get("detected") if cpf else None,
               cpf_passed=len((cpf.get("crossing") or {}).get("order", [])) if cpf else None)
    agent_restarts = [r["t"] for r in s.get("restarts", []) if r["process"].startswith("agent-")]
    if agent_restarts and s.get("coordination_error_max") is not None:
        row["coordination_recovery_s"] = coordination_recovery(run_dir, agent_restarts[0])
    return row


SETTLE_WINDOW_S = 30.0  # sim s the coordination error must stay below the threshold


def coordination_recovery(run_dir: Path, t_restart: float,
                          threshold: float = 4.0) -> dict[str, float | None] | None:
    """Sim s from an agent restart until the coordination error max_i,j |gamma_i - gamma_j|
    is first below `threshold` (`below_s`), until it is below and stays so for
    SETTLE_WINDOW_S or to the end (`settled_s`: the recovery; bursty loss alone can lift the
    error above the threshold later in a long run), and until it stays below to the end
    (`stays_below_s`, 0 if never above); None if the agents left no gamma series."""
    import tomllib

    from shoal.results.summary import RunData

    sc = tomllib.loads((run_dir / "scenario.toml").read_text())
    d = RunData.load(run_dir, sc, [], 0.0)
    series = [d.agent_series(v["id"]) for v in sc["vehicles"]]
    if not series or any("gamma" not in s or not len(s["t"]) for s in series):
        return None
    ticks = [np.round(np.asarray(s["t"], float), 6) for s in series]
    common = ticks[0]
    for tk in ticks[1:]:
        common = np.intersect1d(common, tk)
    common = common[common >= t_restart]
    if not len(common):
        return None
    g = np.column_stack([np.asarray(s["gamma"], float)[np.isin(tk, common)]
                         for s, tk in zip(series, ticks, strict=True)])
    return recovery_times(common, g.max(axis=1) - g.min(axis=1), t_restart, threshold)


def recovery_times(t: np.ndarray, err: np.ndarray, t_restart: float,
                   threshold: float = 4.0) -> dict[str, float | None]:
    """below_s, settled_s, stays_below_s (see coordination_recovery) of an error series err(t),
    t >= t_restart ascending."""
    bad = np.nonzero(err >= threshold)[0]
    good = np.nonzero(err < threshold)[0]
    settled = None
    for k in good:
        later_bad = bad[bad > k]
        if not len(later_bad) or t[later_bad[0]] - t[k] >= SETTLE_WINDOW_S:
            settled = float(t[k] - t_restart)
            break
    return {"below_s": float(t[good[0]] - t_restart) if len(good) else None,
            "settled_s": settled,
            "stays_below_s": 0.0 if not len(bad) else float(t[bad[-1]] - t_restart)}


def fold(rows: list[dict[str, Any]]) -> dict[str, Any]:
    def values(key: str) -> list[float]:
        return [r[key] for r in rows if r.get(key) is not None]

    def least(key: str) -> float | None:
        vals = values(key)
        return min(vals) if vals else None

    rejoins = [x for r in rows for x in r.get("rejoin_time_s", [])]
    clear = values("min_clearance_m")
    checked = values("violations")  # runs with the world's exact check (others: unknown)
    with_goals = [r for r in rows if r.get("goals_total")]
    cpf = [r for r in rows if r.get("cpf_safety_distance_m") is not None
           and r.get("cpf_min_vehicle_distance_m") is not None]
    return {
        "runs": len(rows),
        "violations": int(sum(checked)) if checked else None,
        "violations_unchecked_runs": len(rows) - len(checked),
        "min_clearance_m": min(clear) if clear else None,
        "crashes_unexpected": sum(1 for r in rows if r["crash_unexpected"]),
        "restarts": int(sum(values("restarts"))),
        "rejoin_time_s_max": max(rejoins) if rejoins else None,
        "deadlocks": sum(1 for r in rows if r.get("deadlock")),
        "malformed_dropped": int(sum(values("malformed_dropped"))),
        "coordination_recovery_s_max": _worst_recovery(rows),
        "fallbacks": int(sum(values("fallbacks"))) if values("fallbacks") else None,
        "goals_missed_runs": sum(1 for r in with_goals if (r.get("goals_reached") or 0)
                                 < r["goals_total"]) if with_goals else None,
        "cpf_distance_violations": sum(
            1 for r in cpf if min(r["cpf_min_vehicle_distance_m"],
                                  r.get("cpf_min_virtual_point_distance_m") or np.inf)
            < r["cpf_safety_distance_m"]) if cpf else None,
        "cpf_min_vehicle_distance_m": least("cpf_min_vehicle_distance_m"),
        "cpf_min_virtual_point_distance_m": least("cpf_min_virtual_point_distance_m"),
        "cpf_deadlocks": sum(1 for r in cpf if r.get("cpf_deadlock")) if cpf else None,
    }


def _cell(value: Any, fmt: str = "") -> str:
    """A table cell: `n/a` for a value nobody measured (null in campaign.json)."""
    return "n/a" if value is None else format(value, fmt)


TABLE_HEADER = (f"{'run':>4} {'seed':>5} {'exit':>4} {'viol':>5} {'clear_m':>8} {'restarts':>8} "
                f"{'rejoin_s':>8} {'malformed':>9} {'coord_s':>7} {'fallbk':>6} {'goals':>5} "
                f"{'cpf_d_m':>7} {'cpf_vd_m':>8}")


def table_row(i: int, seed: int, row: dict[str, Any]) -> str:
    """One run's line of the `shoal faults` table (TABLE_HEADER)."""
    rj = max(row["rejoin_time_s"]) if row["rejoin_time_s"] else None
    coord = (row.get("coordination_recovery_s") or {}).get("settled_s")
    return (f"{i:>4} {seed:>5} {row['exit_code']!s:>4} {_cell(row['violations']):>5} "
            f"{_cell(row['min_clearance_m'], '.3f'):>8} {row['restarts']:>8} "
            f"{_cell(rj, '.2f'):>8} {row['malformed_dropped']:>9} {_cell(coord, '.1f'):>7} "
            f"{_cell(row.get('fallbacks')):>6} {_goals_cell(row):>5} "
            f"{_cell(row.get('cpf_min_vehicle_distance_m'), '.3f'):>7} "
            f"{_cell(row.get('cpf_min_virtual_point_distance_m'), '.3f'):>8}")


def _goals_cell(row: dict[str, Any]) -> str:
    total = row.get("goals_total")
    return "n/a" if not total else f"{row.get('goals_reached') or 0}/{total}"


def totals_line(result: dict[str, Any]) -> str:
    """The campaign's `key=value` line: every CAMPAIGN_KEYS entry, `n/a` where null."""
    return " ".join(f"{k}={_cell(result[k])}"
                    for k in (*CAMPAIGN_KEYS, "coordination_recovery_s_max"))


def _worst_recovery(rows: list[dict[str, Any]]) -> float | None:
    """Max over runs of coordination_recovery_s.settled_s (None: no coordinated runs); a run
    whose error never settled below the threshold counts as its whole duration."""
    worst = None
    for r in rows:
        rec = r.get("coordination_recovery_s")
        if not rec:
            continue
        val = rec["settled_s"] if rec.get("settled_s") is not None else r.get("sim_time_s", 0.0)
        worst = val if worst is None else max(worst, val)
    return worst
