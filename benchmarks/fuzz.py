"""Fuzz benchmark: a live default-scenario fleet under 10^4 bad messages on every key it
subscribes to (shoal/fleet/fuzz.py). Prints a table (per key: sent, receivers) and the totals, and
writes benchmarks/results/fuzz.json: sent, expected and counted drops, crashes, publish rate.
Paced by the fleet's ticks; the unpaced flood is benchmarks/flood.py.

    .venv/bin/python -m benchmarks.fuzz [--per-key 10000] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main() -> int:
    sys.path.insert(0, str(ROOT / "tests"))
    from fleet import run_info, start_fleet, stop_fleet, wait_for

    from proto import Keys
    from shoal.fleet.fuzz import clock_ticks, fleet_targets, fuzz, path_listeners
    from shoal.runtime.transport import ZenohBus, ZenohOptions
    from shoal.scenario import load

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--per-key", type=int, default=10_000)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "fuzz.json")
    ap.add_argument("--pace-every", type=int, default=50,
                    help="rounds (one message per key) between waits for the fleet's next tick")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        proc = start_fleet(out, "--duration", "100000")
        try:
            info = run_info(out)
            sc = load(ROOT / "scenarios" / "default.toml")
            keys = Keys(info["run_id"])
            targets = fleet_targets(keys, [v["id"] for v in sc["vehicles"]], path_listeners(sc),
                                    bool(sc["priorities"]))
            bus = ZenohBus(ZenohOptions(connect=[info["endpoint"]]))
            ticks: list[int] = []
            bus.subscribe(keys.clock, clock_ticks(ticks))
            wait_for(lambda: len(ticks) > 20, "the fleet to be under way")
            t0 = time.perf_counter()
            def next_tick() -> None:
                n = ticks[-1]
                wait_for(lambda: ticks[-1] > n, "the fleet's next tick", timeout=120)

            result = fuzz(bus.publish, targets, args.per_key, seed=1,
                          pace=next_tick, pace_every=args.pace_every)
            after = ticks[-1]
            wait_for(lambda: ticks[-1] > after + 50, "the fleet to keep ticking", timeout=600)
            drain_s = time.perf_counter() - t0
            stop_fleet(bus, info["run_id"], proc, source="bench", timeout=300)
        finally:
            if proc.poll() is None:
                proc.kill()
        s = json.loads((out / "summary.json").read_text())
    crashed = [p for p in s["processes"] if p["exit_code"] != 0]
    print(f"{'key':<40} {'sent':>7} {'receivers':>9}")
    for t in targets:
        print(f"{t.key.split('/', 2)[2]:<40} {result['sent'][t.key]:>7} {t.receivers:>9}")
    report = {
        "per_key": args.per_key, "keys": len(targets),
        "sent": sum(result["sent"].values()),
        "expected_drops": result["expected_drops"],
        "malformed_dropped": s["messages"]["malformed_dropped"],
        "crashed_processes": [f"{p['role']}-{p['id']}: exit {p['exit_code']}" for p in crashed],
        "exit_code": proc.returncode,
        "by_class": s["messages"]["by_class"]["malformed_dropped"],
        "publish_rate_per_s": round(sum(result["sent"].values()) / result["seconds"], 1),
        "fuzz_and_drain_s": round(drain_s, 2),
    }
    print(" ".join(f"{k}={v}" for k, v in report.items()))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1))
    return 0 if not crashed and report["malformed_dropped"] == report["expected_drops"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
