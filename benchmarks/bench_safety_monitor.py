"""World safety check cost per physics step on road_3way_6 (6 vehicles, 3 lanes), with and
without the broad phase; prints and writes benchmarks/results/safety_monitor.json.
Run: .venv/bin/python -m benchmarks.bench_safety_monitor [RUN_DIR]
(RUN_DIR: replay the true poses of a recorded run, else the scenario's straight-line drive)."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from shoal import scenario as sc
from simworld.safety import SafetyMonitor

ROOT = Path(__file__).resolve().parent.parent


def poses_of(run_dir: Path | None, scen: dict, steps: int) -> np.ndarray:
    n = len(scen["vehicles"])
    if run_dir is not None:
        with np.load(run_dir / "series" / "world.npz") as z:
            return z["pose"][:, : 3 * n].reshape(-1, n, 3)[:steps]
    start = np.array([v["start"] for v in scen["vehicles"]], float)
    t = np.arange(steps)[:, None] * 0.02
    out = np.repeat(start[None], steps, axis=0)
    out[..., 0] += 6.0 * t * np.cos(start[:, 2])
    out[..., 1] += 6.0 * t * np.sin(start[:, 2])
    return out


def bench(monitor: SafetyMonitor, poses: np.ndarray) -> float:
    t0 = time.perf_counter()
    for k, p in enumerate(poses):
        monitor.check(0.01 * k, p)
    return (time.perf_counter() - t0) / len(poses) * 1e3


def main() -> None:
    scen = sc.load(ROOT / "scenarios" / "road_3way_6.toml")
    run_dir = Path(sys.argv[1]) if len(sys.argv) > 1 else None
    poses = poses_of(run_dir, scen, 400)
    fast, slow = SafetyMonitor(scen), SafetyMonitor(scen)
    slow._far = lambda kind, h_bound, c_bound: False  # every exact call
    fast_ms, slow_ms = bench(fast, poses), bench(slow, poses)
    print(f"broad phase: {fast_ms:.2f} ms/step "
          f"(skipped {fast.skipped} of {fast.skipped + fast.exact_calls})")
    print(f"exact only:  {slow_ms:.2f} ms/step")
    out = ROOT / "benchmarks" / "results" / "safety_monitor.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"steps": len(poses), "broad_phase_ms_per_step": fast_ms,
                               "exact_only_ms_per_step": slow_ms, "skipped": fast.skipped,
                               "exact_calls": fast.exact_calls}, indent=2))
    print(f"written {out}")


if __name__ == "__main__":
    main()
