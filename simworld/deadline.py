"""Deadline bookkeeping of the world (docs/summary.md `deadline`): per vehicle and tick, did
its command for tick k arrive before the world applied tick k's commands, how long after the
world published state k it arrived (wall ms), and how old the command the world applied was.

A command's age is counted in sim time against the tick being integrated: 0 ms when the
vehicle answered this tick, k - j control periods when the world still holds (failsafe) the
command that answered tick j.
"""

from __future__ import annotations

from typing import Any

import numpy as np


class DeadlineStats:
    def __init__(self, ids: list[int], ticks: int, dt: float) -> None:
        self.ids, self.dt = ids, dt
        n = len(ids)
        self.response_ms = np.full((ticks + 1, n), np.nan, np.float32)
        self.age_ms = np.full((ticks + 1, n), np.nan, np.float32)
        self.late = np.zeros(n, int)
        self.applied_tick = np.full(n, -1)  # tick answered by the command held per vehicle
        self.overruns = 0  # realtime ticks the world itself started late (behind the wall)
        self.late_arrivals = 0  # Commands that came for another tick or after the deadline
        self.lockstep_timeouts = 0  # lockstep waits for the tick's Commands that timed out

    def answered(self, k: int, i: int, response_s: float) -> None:
        """Vehicle index i's command for tick k arrived response_s after state k went out."""
        if 0 <= k < len(self.response_ms):
            self.response_ms[k, i] = 1e3 * response_s

    def applied(self, k: int, fresh: np.ndarray) -> None:
        """Tick k's commands are applied; fresh[i]: vehicle i answered tick k in time."""
        self.late += ~fresh
        self.applied_tick[fresh] = k
        held = self.applied_tick >= 0
        age = np.where(held, (k - self.applied_tick) * self.dt * 1e3, np.nan)
        self.age_ms[k] = age

    def summary(self) -> dict[str, Any]:
        def per_vehicle(a: np.ndarray, q: float) -> dict[str, float | None]:
            out: dict[str, float | None] = {}
            for i, vid in enumerate(self.ids):
                col = a[:, i][np.isfinite(a[:, i])]
                out[str(vid)] = round(float(np.percentile(col, q)), 3) if col.size else None
            return out

        return {"late_commands": dict(zip(map(str, self.ids), self.late.tolist(), strict=True)),
                "late_commands_total": int(self.late.sum()),
                "command_age_p99_ms": per_vehicle(self.age_ms, 99),
                "command_age_max_ms": per_vehicle(self.age_ms, 100),
                "response_ms_p50": per_vehicle(self.response_ms, 50),
                "response_ms_p99": per_vehicle(self.response_ms, 99),
                "world_overruns": self.overruns}
