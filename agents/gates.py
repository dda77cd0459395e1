"""What a vehicle waits for before it steps a lockstep tick (bounded, counted waits in
agents/process.py): the neighbours' PathInfo of the last PathInfo tick, and with
`network.priority_order` the higher-priority neighbours' PathInfo of this tick.

Deliveries then do not depend on thread timing; loss is decided afterwards by the link model,
as if on the air.
"""

from __future__ import annotations

from collections.abc import Callable


class LockstepGates:
    def __init__(self, vid: int, ids: list[int], dt: float, path_period: float,
                 path_sources: set[int] | None, first_incarnation: bool) -> None:
        self.vid, self.ids, self.dt, self.path_period = vid, ids, dt, path_period
        self.path_sources = path_sources  # the neighbours whose PathInfo the controller uses
        self.tokens_seen: set[int] = set()  # agents whose liveliness token reached this one
        self.path_heard: dict[int, float] = {}  # neighbour id -> send time of latest PathInfo
        # the world starts tick 0 only once every agent is up, so a first incarnation knows
        # them all alive (its own token view may lag the world's); a restarted agent learns
        # from the tokens, since a dead neighbour has none to tell it
        self.live_agents: set[int] = set(ids) if first_incarnation else set()

    def heard(self, vid: int, t: float) -> None:
        self.path_heard[vid] = max(t, self.path_heard.get(vid, -1.0))

    def agent_alive(self, vid: int, up: bool) -> None:
        (self.live_agents.add if up else self.live_agents.discard)(vid)
        if up:
            self.tokens_seen.add(vid)

    def peers_reachable(self) -> bool:
        """Every vehicle whose PathInfo this controller uses has been heard alive, i.e. the
        links to them exist, so their first PathInfo cannot be lost to a mesh still forming
        (the world starts on its own view of the tokens)."""
        others = set(self.ids) - {self.vid}
        sources = others if self.path_sources is None else set(self.path_sources) & others
        return sources <= self.tokens_seen

    def neighbour_paths_ready(self, t: float) -> bool:
        """If the previous tick was a PathInfo tick, every live neighbour's PathInfo of that
        tick is here."""
        t_prev = t - self.dt
        if t_prev < -1e-9:
            return True
        k = round(t_prev / self.path_period)
        if abs(k * self.path_period - t_prev) > 1e-6:
            return True
        return all(self.path_heard.get(j, -1.0) >= t_prev - 1e-6 for j in self.live_agents
                   if j != self.vid and (self.path_sources is None or j in self.path_sources))

    def higher_priority_ready(self, t: float, priority: Callable[[int], int]) -> bool:
        """network.priority_order: every live higher-priority neighbour has published its
        PathInfo of this tick, so its current rate and command are used instead of last
        tick's (a cycle of differing priority vectors only costs the bounded wait)."""
        mine = priority(self.vid)
        return all(self.path_heard.get(j, -1.0) >= t - 1e-6 for j in self.live_agents
                   if j != self.vid and priority(j) > mine)
