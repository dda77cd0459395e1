"""Summary keys of fault runs (docs/summary.md, "Faults and restarts"): `faults`, `restarts`,
`rejoin_time_s`, the launcher's restart waits that timed out (`lockstep.wait_timeouts`)."""

from __future__ import annotations

import json
from typing import Any


def launcher_wait_timeouts(d: Any) -> dict[str, int]:
    """The launcher's bounded waits that timed out, from faults.json: `restart_up`, each
    RESTART_UP_TIMEOUT_S wait for a restarted process's token that expired (the launcher then
    restarted it again, `up_retry`, or resumed the clock without it, `up_timeout`)."""
    path = d.run_dir / "faults.json"
    if not path.exists():
        return {}
    log = json.loads(path.read_text()).get("log", [])
    n = sum(1 for e in log if e.get("action") in ("up_retry", "up_timeout"))
    return {"restart_up": n} if n else {}


def fault_summary(d: Any) -> dict[str, Any]:
    path = d.run_dir / "faults.json"
    if not path.exists():
        return {"faults": [], "restarts": [], "rejoin_time_s": []}
    data = json.loads(path.read_text())
    log = data.get("log", [])
    rejoins = list(d.world.get("rejoins", []))
    restarts, rejoin_times = [], []
    for e in log:
        if e["action"] != "restart":
            continue
        row: dict[str, Any] = {"process": e["process"], "t": e["t"],
                               "incarnation": e.get("incarnation"), "rejoin_time_s": None}
        if e["process"].startswith("agent-"):
            vid = int(e["process"].split("-")[1])
            hit = next((r for r in rejoins if r["id"] == vid and r["t_applied"] >= e["t"] - 1e-9),
                       None)
            if hit is not None:
                rejoins.remove(hit)
                row["rejoin_time_s"] = round(max(0.0, hit["t_applied"] - e["t"]), 3)
                rejoin_times.append(row["rejoin_time_s"])
        restarts.append(row)
    injected = [e for e in log if e["action"] in ("kill", "stop", "cont")]
    return {"faults": {"planned": data.get("planned", []), "injected": injected},
            "restarts": restarts, "rejoin_time_s": rejoin_times}
