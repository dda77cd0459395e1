"""The supervisor process: watches liveliness of every role and publishes the priority vector.

Desired priorities come from the scenario (vehicle `priority`, default its id). With
`priorities = true` the vector is made consistent with the agents' active-constraint reports
(Command.diag.active / active_gamma) by the consistency graph (4.35) and Algorithm 1; it is
published at supervisor.rate (sim time) and at once when it changes. The reports come in the
world's TickRecord (one message per tick carrying every Command), not from each vehicle.
Without `priorities` the vector is the desired one for good: the supervisor then follows the
world's progress Clock (a few per wall second) instead of every tick and re-publishes it at
supervisor.rate of sim time, at most at that pace.
"""

from __future__ import annotations

from typing import Any

from proto import Clock, Command, Diagnostics, Event, Priorities, TickRecord, key_class
from shoal.runtime.node import Node
from supervisor.priority import consistency_graph, consistent_priorities, desired_priorities

STALE_TICKS = 5  # a vehicle this many ticks behind no longer holds the computation back


class Supervisor:
    def __init__(self, node: Node) -> None:
        self.node = node
        sc = node.scenario
        self.ids = [v["id"] for v in sc["vehicles"]]
        self.desired = desired_priorities(sc)
        self.gate = bool(sc["priorities"])
        self.period = 1.0 / sc["supervisor"]["rate"]
        self.next_t = 0.0
        self.reports: dict[int, set[int]] = {vid: set() for vid in self.ids}
        self.ticks: dict[int, int] = {vid: -1 for vid in self.ids}  # latest report per vehicle
        self.dirty = False  # a report changed since the last computation
        self.current = dict(self.desired)
        self.seq = 0
        self.changes: list[dict[str, Any]] = []
        self.alive_log: list[dict[str, Any]] = []

    def on_record(self, key: str, record: TickRecord) -> None:
        """Every Command of the world's tick record, in the order the world received them."""
        for item_key, payload in zip(record.keys, record.payloads, strict=False):
            if key_class(item_key) == "cmd":
                msg = self.node.receive(item_key, payload, Command)
                if msg is not None:
                    self.on_cmd(item_key, msg)

    def on_progress(self, key: str, clock: Clock) -> None:
        """No consistency to keep: publish the desired vector when due."""
        if not clock.final and clock.t + 1e-9 >= self.next_t:
            self.update(clock.t)

    def on_cmd(self, key: str, msg: Command) -> None:
        if msg.diag is not None:
            self.on_diag(msg.diag)

    def on_diag(self, msg: Diagnostics) -> None:
        if msg.id not in self.reports:
            return
        report = set(msg.active) | set(msg.active_gamma)
        self.dirty |= report != self.reports[msg.id]
        self.reports[msg.id] = report
        self.ticks[msg.id] = max(self.ticks[msg.id], msg.tick)
        # compute on whole ticks only: a graph mixing tick k and k-1 reports flickers
        # (measured: a swap and its undo at the same t); a silent vehicle stops blocking
        # after STALE_TICKS
        complete = min(self.ticks.values()) >= msg.tick \
            or msg.tick - min(self.ticks.values()) > STALE_TICKS
        if complete and (self.dirty or msg.t + 1e-9 >= self.next_t):
            self.dirty = False
            self.update(msg.t)

    def on_alive(self, key: str, up: bool) -> None:
        role = "/".join(key.split("/")[-2:])
        self.alive_log.append({"who": role, "alive": up})

    def update(self, t: float) -> None:
        """Recompute the vector; publish it when it changed or is due (sim time t)."""
        if self.gate:
            graph = consistency_graph(self.reports, self.ids)
            vector = consistent_priorities(self.desired, graph)
        else:
            vector = dict(self.desired)
        changed = vector != self.current
        due = t + 1e-9 >= self.next_t
        if changed:
            self.changes.append({"t": t, "priorities": {str(k): v for k, v in vector.items()}})
            self.current = vector
        if not (changed or due):
            return
        if due:
            self.next_t = t + self.period
        self.seq += 1
        out = Priorities(t=t, priorities={str(k): v for k, v in vector.items()}, seq=self.seq)
        self.node.publish(self.node.keys.priorities, out)
        if changed:
            self.node.publish(self.node.keys.events, Event(
                t=t, level="info", source="supervisor",
                text=f"priorities changed to {out.priorities}"))


def subscribe(node: Node, sup: Supervisor) -> None:
    """Every subscription of the supervisor; the handlers run on the main loop."""
    if sup.gate:
        node.subscribe(node.keys.record, TickRecord, sup.on_record)
    else:
        node.subscribe(node.keys.progress, Clock, sup.on_progress)
    node.watch_alive(node.keys.alive_all, sup.on_alive)


def main(node: Node) -> int:
    sup = Supervisor(node)
    subscribe(node, sup)
    node.announce((node.keys.priorities,))
    node.run()
    node.write_outputs(None, {"priority_changes": sup.changes, "liveliness": sup.alive_log})
    return 0
