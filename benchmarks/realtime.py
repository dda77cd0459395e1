"""Realtime deadline benchmark: the fleets that must keep their control period in
`--mode realtime`, and the road scenarios' lockstep speed. Prints a table and writes
benchmarks/results/realtime.json.

    .venv/bin/python -m benchmarks.realtime [--only NAME ...] [--cmpf-duration 60]
        [--set KEY=VALUE ...]   (passed to every run, e.g. run.realtime_priority=0)

Per run: late commands (the world applied an older command because the tick's had not
arrived), the 99th percentile of the applied command's age and of the response time (state out
to command in), world overruns (ticks the world itself started a period late), the exact
safety check's violations and how far it trailed the fleet, QP fallbacks and goals. Run it on
an otherwise idle machine.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

RUNS = [  # (name, scenario, mode, duration or None for the scenario's own)
    ("road_3way_6 realtime", "road_3way_6", "realtime", None),
    ("road_winding_3 realtime", "road_winding_3", "realtime", None),
    ("road_winding_3 lockstep", "road_winding_3", "lockstep", None),
    ("cmpf_auv_50 realtime", "cmpf_auv_50", "realtime", "cmpf"),
]


def run(scenario: str, mode: str, duration: float | None, out: Path,
        sets: tuple[str, ...] | list[str] = ()) -> dict:
    args = [sys.executable, "-m", "shoal", "run", str(ROOT / "scenarios" / f"{scenario}.toml"),
            "--mode", mode, "--out", str(out), "--quiet",
            *(a for x in sets for a in ("--set", x))]
    if duration is not None:
        args += ["--duration", str(duration)]
    proc = subprocess.run(args, capture_output=True, text=True, cwd=ROOT)
    if proc.returncode != 0:
        raise SystemExit(f"{scenario} {mode} failed: {proc.stderr.strip()}")
    s = json.loads((out / "summary.json").read_text())
    d = s["deadline"]
    worst = lambda table: max((v for v in table.values() if v is not None), default=None)
    safety = s.get("safety") or {}
    goals = s.get("goals") or {}
    return {"scenario": scenario, "mode": mode, "sim_time_s": s["sim_time_s"],
            "speed_ratio": s["speed_ratio"],
            "fifo_priority": sorted({v for v in d.get("fifo_priority", {}).values()},
                                    key=lambda v: (v is None, v)),
            "late_commands": d["late_commands_total"],
            "command_age_p99_ms": worst(d["command_age_p99_ms"]),
            "response_ms_p99": worst(d["response_ms_p99"]),
            "world_overruns": d["world_overruns"],
            "wait_timeouts": s["lockstep"]["wait_timeouts_total"],
            "failsafe_events": s["failsafe"]["events"],
            "violations": safety.get("violations"),
            "check_lag_max_s": safety.get("check_lag_max_s"),
            "fallbacks": s["qp"]["fallbacks"],
            "goals": f"{goals.get('reached')}/{goals.get('total')}" if goals else None}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", nargs="*", help="scenario names to run (default: all)")
    ap.add_argument("--cmpf-duration", type=float, default=60.0,
                    help="sim s of the 50-AUV realtime run")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="scenario override for every run (shoal run --set)")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "realtime.json")
    args = ap.parse_args()
    load0 = os.getloadavg()[0]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, (label, scenario, mode, duration) in enumerate(RUNS):
            if args.only and scenario not in args.only:
                continue
            dur = args.cmpf_duration if duration == "cmpf" else duration
            rows.append({"run": label, **run(scenario, mode, dur, Path(tmp) / f"r{i}", args.set)})
    load1 = os.getloadavg()[0]
    print(f"load average before / after: {load0:.2f} / {load1:.2f}")
    cols = ["run", "sim_time_s", "speed_ratio", "fifo_priority", "late_commands",
            "command_age_p99_ms", "response_ms_p99", "world_overruns", "wait_timeouts",
            "violations", "check_lag_max_s", "fallbacks", "goals"]
    print(" | ".join(cols))
    for r in rows:
        print(" | ".join(str(r[c]) for c in cols))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"load_average": [load0, load1], "set": args.set,
                                    "runs": rows}, indent=2))
    print(f"written {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
