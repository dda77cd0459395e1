"""World safety check cost per physics step on road_3way_6 (6 vehicles, 3 lanes), with and
without the broad phase. Run: .venv/bin/python benchmarks/bench_safety_monitor.py [RUN_DIR]
(RUN_DIR: replay the true poses of a recorded run, else the scenario's straight-line drive)."""

from __future__ import annotations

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
    print(f"broad phase: {bench(fast, poses):.2f} ms/step "
          f"(skipped {fast.skipped} of {fast.skipped + fast.exact_calls})")
    print(f"exact only:  {bench(slow, poses):.2f} ms/step")


if __name__ == "__main__":
    main()
