"""The vehicle's side of the emulated radio links (docs/mpf.md, 'network'): one seeded loss and
latency model per link (`shoal.net.LinkModel`) and the queue of messages waiting for their
delivery time, released in sim time by the vehicle loop."""

from __future__ import annotations

import heapq
from collections.abc import Iterator
from typing import Any

import numpy as np

from shoal.net import LinkModel


class LinkEmulation:
    def __init__(self, config: dict[str, Any], seed: int) -> None:
        self.config, self.seed = config, seed
        self.links: dict[str, LinkModel] = {}
        self.pending: list[tuple[float, int, str, Any]] = []  # (release t, seq, kind, msg)
        self._seq = 0

    def deliver(self, name: str, t_sent: float, p_rx: np.ndarray, p_tx: np.ndarray
                ) -> float | None:
        """Sim time link `name` delivers a message sent at t_sent, or None if it is lost."""
        model = self.links.get(name)
        if model is None:
            model = self.links[name] = LinkModel(self.config, self.seed, name)
        return model.deliver(t_sent, p_rx, p_tx)

    def queue(self, t_rx: float, kind: str, msg: Any) -> None:
        self._seq += 1
        heapq.heappush(self.pending, (t_rx, self._seq, kind, msg))

    def due(self, t: float) -> Iterator[tuple[float, str, Any]]:
        """(delivery t, kind, message) of every queued message due by sim time t, in order."""
        while self.pending and self.pending[0][0] <= t + 1e-9:
            t_rx, _, kind, msg = heapq.heappop(self.pending)
            yield t_rx, kind, msg

    def counters(self) -> dict[str, Any]:
        return {name: m.counters() for name, m in sorted(self.links.items())}
