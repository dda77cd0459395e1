"""World safety check (simworld/safety.py) cost per physics step: N = 3, 6, 10, 30, 50 road
vehicles x 0 or 3 lane limits of 11 control points, the broad phase against the brute force
(every exact call on every pair, every step) in the same run, and the same summary from both.
Prints a table and writes benchmarks/results/safety_monitor.json.
Run: .venv/bin/python -m benchmarks.bench_safety_monitor [--steps 300] [--brute-steps 10]

The fleet drives a winding three-lane-limit road at 6-8 m/s with a physics step of 0.01 s: two
carriageways, vehicles 20 m apart in each, a small lateral weave so the minima keep moving.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from shoal import scenario as sc
from simworld.safety import SafetyMonitor

ROOT = Path(__file__).resolve().parent.parent
DT = 0.01  # s, physics step
SPACING = 20.0  # m between vehicles of one carriageway


def road(x: np.ndarray, length: float) -> np.ndarray:
    """Centre line y(x) of the winding road."""
    return 4.0 * np.sin(2 * np.pi * x / length * 2)


def fleet_scenario(n: int, lanes: int) -> tuple[dict, np.ndarray, float]:
    length = max(120.0, SPACING * (n + 1) / 2 + 60.0)
    xs = np.linspace(-length / 2, length / 2, 11)
    data = {"safety": {"body_axes": [2.0, 1.2]},
            "vehicles": [{"id": i + 1, "start": [0.0, 0.0, 0.0]} for i in range(n)]}
    if lanes:
        data["lanes"] = [{"id": k + 1, "degree": 3, "control_points":
                          np.c_[xs, road(xs, length) + off].tolist()}
                         for k, off in enumerate([-6.0, 0.0, 6.0][:lanes])]
    side = np.where(np.arange(n) % 2 == 0, -3.0, 3.0)
    x0 = -length / 2 + 10.0 + SPACING * (np.arange(n) // 2)
    speed = np.where(np.arange(n) % 2 == 0, 6.0, 8.0)
    return sc.resolve(data, "bench"), np.c_[x0, side, speed], length


def trajectory(start: np.ndarray, length: float, steps: int) -> np.ndarray:
    """(steps, N, 3) poses: along the road at each vehicle's speed, weaving +-0.6 m."""
    t = np.arange(steps)[:, None] * DT
    x = start[None, :, 0] + start[None, :, 2] * t
    x = (x + length / 2 - 10.0) % (length - 20.0) - length / 2 + 10.0
    weave = 0.6 * np.sin(0.9 * t + np.arange(start.shape[0])[None])
    y = road(x, length) + start[None, :, 1] + weave
    dy = np.gradient(y, axis=0) / DT
    heading = np.arctan2(dy, start[None, :, 2])
    return np.stack([x, y, heading], axis=-1)


def run(monitor: SafetyMonitor, poses: np.ndarray) -> np.ndarray:
    out = np.zeros(len(poses))
    for k, p in enumerate(poses):
        t0 = time.perf_counter()
        monitor.check(DT * k, p)
        out[k] = time.perf_counter() - t0
    return out * 1e3


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--brute-steps", type=int, default=10)
    args = ap.parse_args()
    rows = []
    print(f"load average {os.getloadavg()}")
    print(f"{'N':>3} {'lanes':>5} {'new ms/step':>12} {'p99':>7} {'1st step':>9} "
          f"{'brute ms/step':>14} {'brute/new':>10} {'exact calls/step':>17} {'same':>5}")
    for n in (3, 6, 10, 30, 50):
        for lanes in (0, 3):
            scen, start, length = fleet_scenario(n, lanes)
            poses = trajectory(start, length, args.steps)
            new, brute = SafetyMonitor(scen), SafetyMonitor(scen, broad_phase=False)
            t_new = run(new, poses)
            t_brute = run(brute, poses[:args.brute_steps])
            ref = SafetyMonitor(scen)  # same steps as the brute force, for the equality check
            run(ref, poses[:args.brute_steps])
            keys = ("violations", "min_clearance_by_class", "barrier_min", "events")
            same = all(ref.summary()[k] == brute.summary()[k] for k in keys)
            row = {"vehicles": n, "lanes": lanes, "steps": args.steps,
                   "brute_steps": args.brute_steps,
                   "new_ms_mean": float(t_new[1:].mean()),
                   "new_ms_p99": float(np.percentile(t_new[1:], 99)),
                   "new_first_step_ms": float(t_new[0]),
                   "brute_ms_mean": float(t_brute.mean()),
                   "exact_calls_per_step": new.exact_calls / args.steps,
                   "pairs_per_step": (new.exact_calls + new.skipped) / args.steps,
                   "same_summary_as_brute": same,
                   "summary": {k: new.summary()[k] for k in keys[:3]}}
            rows.append(row)
            print(f"{n:>3} {lanes:>5} {row['new_ms_mean']:>12.3f} {row['new_ms_p99']:>7.2f} "
                  f"{row['new_first_step_ms']:>9.1f} {row['brute_ms_mean']:>14.2f} "
                  f"{row['brute_ms_mean'] / row['new_ms_mean']:>10.1f} "
                  f"{row['exact_calls_per_step']:>8.2f} of {row['pairs_per_step']:<6.0f} "
                  f"{'yes' if same else 'NO':>5}", flush=True)
    out = ROOT / "benchmarks" / "results" / "safety_monitor.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"load_average": os.getloadavg(), "physics_dt_s": DT,
                               "rows": rows}, indent=2))
    print(f"written {out}")


if __name__ == "__main__":
    main()
