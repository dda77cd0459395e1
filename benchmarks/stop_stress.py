"""Stop stress: `shoal run` started N times in a row (a 2-vehicle fleet: 5 processes and the
launcher) and stopped with SIGINT mid-run, one of them started with SIGINT ignored (the way a
shell starts a background job). A run passes when the launcher exits 130 within the stop grace
after the SIGINT, every fleet process is gone by then, and summary.json and every process's
stats file are written. `--flood RATE` floods the fleet (shoal/fleet/fuzz.py) through the stop.
Prints a line per run and the pass count; writes benchmarks/results/stop_stress.json.

    .venv/bin/python -m benchmarks.stop_stress [--runs 20] [--flood 14000]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent


def alive(pid: int) -> bool:
    """Running (not gone, not a zombie waiting to be reaped)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(") ", 1)[1][0] != "Z"
    except (OSError, IndexError):
        return False


def one_run(i: int, tmp: Path, scenario: Path, ids: list[int], ticks_before: int,
            sigint_ignored: bool, flood_rate: float | None, grace: float) -> dict[str, Any]:
    from fleet import fleet_session, reap, run_info, start_fleet, wait_for

    from proto import Keys
    from shoal.fleet.fuzz import clock_ticks, flood, flood_pool, flood_targets

    out = tmp / f"run-{i}"
    proc = start_fleet(out, str(scenario), "--duration", "100000",
                       sigint_ignored=sigint_ignored)
    row: dict[str, Any] = {"run": i, "sigint_ignored": sigint_ignored, "ticks_before": ticks_before}
    bus = None
    try:
        info = run_info(out)
        keys = Keys(info["run_id"])
        bus = fleet_session(info, ids)
        ticks: list[int] = []
        bus.subscribe(keys.clock, clock_ticks(ticks))
        wait_for(lambda: ticks and ticks[-1] >= ticks_before, f"tick {ticks_before}")
        pids = {f"{p['role']}-{p['id']}" if p["id"] else p["role"]: p["pid"]
                for p in json.loads((out / "processes.json").read_text())}
        flooder = None
        if flood_rate:
            pool = flood_pool(flood_targets(keys, ids), ids, seed=i)
            flooder = threading.Thread(target=flood, args=(bus.publish, pool, 3 * grace,
                                                           flood_rate),
                                       kwargs={"stop": lambda: proc.poll() is not None},
                                       daemon=True)
            flooder.start()
            time.sleep(1.0)  # let the flood build up before the stop (load, not sync)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        try:
            proc.communicate(timeout=grace)
            row["launcher_exit"] = proc.returncode
        except subprocess.TimeoutExpired:
            row["launcher_exit"] = None
        row["stop_s"] = round(time.monotonic() - t0, 2)
        row["left_running"] = sorted(n for n, pid in pids.items() if alive(pid))
        if flooder is not None:
            flooder.join(timeout=5)
        stats = {p.stem for p in (out / "stats").glob("*.json")}
        row["stats_missing"] = sorted(n for n in pids if n not in stats)
        row["summary"] = (out / "summary.json").exists()
    except AssertionError as exc:
        row["error"] = str(exc)
    finally:
        if bus is not None:
            bus.close()
        row["orphans"] = reap(proc, out)
    row["passed"] = (row.get("launcher_exit") == 130 and not row.get("left_running")
                     and not row.get("stats_missing") and row.get("summary", False)
                     and not row["orphans"] and "error" not in row)
    return row


def main() -> int:
    sys.path.insert(0, str(ROOT / "tests"))
    from shoal.fleet.fuzz import two_vehicle_scenario
    from shoal.fleet.launcher import STOP_GRACE_S
    from shoal.scenario import load

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--ignored-run", type=int, default=None,
                    help="the run started with SIGINT ignored (default: the middle one)")
    ap.add_argument("--flood", type=float, default=None, metavar="RATE",
                    help="flood the fleet at RATE messages/s through the stop")
    ap.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "default.toml")
    ap.add_argument("--out", type=Path,
                    default=ROOT / "benchmarks" / "results" / "stop_stress.json")
    args = ap.parse_args()
    ignored = args.runs // 2 if args.ignored_run is None else args.ignored_run
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        scenario = two_vehicle_scenario(args.scenario, Path(tmp) / "stop2.toml")
        ids = [v["id"] for v in load(scenario)["vehicles"]]
        for i in range(args.runs):
            ticks_before = 1 + (37 * i) % 150  # mid-run, at a different tick each time
            row = one_run(i, Path(tmp), scenario, ids, ticks_before, i == ignored, args.flood,
                          STOP_GRACE_S)
            rows.append(row)
            print(f"run {i:2d}: {'PASS' if row['passed'] else 'FAIL'} at tick >= {ticks_before:3d}"
                  f"{' (SIGINT ignored)' if row['sigint_ignored'] else '':<18} stop "
                  f"{row.get('stop_s', '-')} s, exit {row.get('launcher_exit')}, left "
                  f"{row.get('left_running')}, stats missing {row.get('stats_missing')}, "
                  f"summary {row.get('summary')}{' ' + row['error'] if 'error' in row else ''}",
                  flush=True)
    passed = sum(r["passed"] for r in rows)
    stops = [r["stop_s"] for r in rows if "stop_s" in r]
    report = {"runs": len(rows), "passed": passed, "grace_s": STOP_GRACE_S,
              "flood_rate": args.flood, "stop_s_max": max(stops, default=None),
              "stop_s_mean": round(sum(stops) / len(stops), 2) if stops else None,
              "load": os.getloadavg(), "per_run": rows}
    print(f"passed {passed} / {len(rows)}; stop time max {report['stop_s_max']} s, mean "
          f"{report['stop_s_mean']} s (grace {STOP_GRACE_S} s); load "
          f"{tuple(round(x, 2) for x in report['load'])}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1))
    return 0 if passed == len(rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
