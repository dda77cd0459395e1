"""What a summary is built from: RunData, the stats and series files the processes leave in
RUN_DIR (restarted processes' files merged into one series per name)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np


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


def num(x: Any) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if np.isfinite(x) else None

def merge_incarnations(series: dict[str, dict[str, np.ndarray]]) -> None:
    """Append each restarted process's series (`agent-2@1`, ...) to its base name's, in order
    (a SIGKILLed incarnation leaves none), so per-vehicle sections see the whole run."""
    for name in sorted((n for n in series if "@" in n), key=lambda n: int(n.split("@")[1])):
        base = name.split("@")[0]
        part = series.pop(name)
        if base not in series:
            series[base] = part
            continue
        old = series[base]
        series[base] = {k: np.concatenate([old[k], part[k]]) for k in old
                        if k in part and old[k].shape[1:] == part[k].shape[1:]}
