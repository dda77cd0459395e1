"""Failsafe bookkeeping of the world: which vehicles answered, which hold their last command or
stop, which agents vanished and came back (docs/faults.md).

A vehicle whose commands stop holds its last command for world.failsafe_hold_s of sim time,
then is commanded zero (stop). A vehicle that let one lockstep wait time out is not waited for
again until it answers; one whose agent's liveliness token comes back is timed until its first
applied command (`rejoins`).
"""

from __future__ import annotations

from typing import Any

import numpy as np


class Failsafe:
    def __init__(self, ids: list[int], hold_s: float) -> None:
        self.ids, self.hold_s = ids, hold_s
        n = len(ids)
        self.last_cmd_t = np.zeros(n)
        self.active = np.zeros(n, bool)
        self.ticks = np.zeros(n, int)
        self.events = 0
        self.unresponsive: set[int] = set()  # let a lockstep wait time out, not answered since
        self.down: set[int] = set()  # agents whose token vanished
        self.rejoining: dict[int, float] = {}  # vid -> sim t its token came back
        self.rejoins: list[dict[str, Any]] = []

    def answered(self, vid: int) -> None:
        self.unresponsive.discard(vid)  # it answers again: wait for it again

    def agent_alive(self, vid: int, up: bool, t: float) -> None:
        if not up:
            self.down.add(vid)
        elif vid in self.down:
            self.down.discard(vid)
            self.unresponsive.discard(vid)
            self.rejoining[vid] = t

    def apply(self, cmds: dict[int, Any], u: np.ndarray, t: float) -> list[int]:
        """Write each vehicle's command row of `u` for the period from t: its fresh command,
        else its held one, else zero after hold_s. Returns the ids whose failsafe starts now."""
        started = []
        for i, vid in enumerate(self.ids):
            cmd = cmds.get(vid)
            if cmd is not None:
                u[i] = cmd.u
                self.last_cmd_t[i] = t
                if vid in self.rejoining:
                    self.rejoins.append({"id": vid, "t_alive": self.rejoining.pop(vid),
                                         "t_applied": t})
                self.active[i] = False
                continue
            if not self.active[i]:
                self.active[i] = True
                self.events += 1
                started.append(vid)
            self.ticks[i] += 1
            if t - self.last_cmd_t[i] >= self.hold_s:
                u[i] = 0.0
        return started
