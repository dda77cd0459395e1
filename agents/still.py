"""When a neighbour is known not to move: its agent is gone (liveliness token lost) and the world
stops a vehicle whose commands stop (docs/cpf.md "Dead neighbours").

A vehicle whose agent died moves on for at most: the tick it was computing (its last command is
held over one period), the world's `failsafe_hold_s` (its last command held), and the time the
token's loss took to reach this agent. Under (A6) (a Clock or a token reaches an agent within
one control period of being sent):
* its last computed tick T_d is at most t_new + dt, t_new the newest Clock this agent has
  received when it learns of the loss (the world can be at most one tick further, and the dead
  agent computed no tick the world had not reached), so the vehicle stops moving by
  t_new + 2 dt + failsafe_hold_s and its path variable stops at t_new + 2 dt;
* a restarted agent re-initialises its path variable (docs/faults.md "Restarted agent"): the
  jump is bounded by nothing, so its virtual point is unknown until a PathInfo it sent after its
  token came back arrives (`rejoined`);
* a restarted agent sends its first command after it declared its token (node.announce), so
  the world applies it at a tick reached after the declaration; the token is here within a
  period, so that tick is at least t_new - dt, t_new the newest Clock here when the token
  comes back: the vehicle and its path variable are still until then.
A token lost to a partition (a router between the hosts) while the agent lives breaks (A6);
on one host (peer mode) a token is lost only with its process.
Pure: no I/O, sim times in, intervals out.
"""

from __future__ import annotations

import math

Interval = tuple[float, float]  # [start, end] in sim s; end = inf while the agent is gone


class StillNeighbours:
    """Per neighbour, the sim-time intervals in which its vehicle (`vehicle`) and its path
    variable (`gamma`) are known not to move."""

    def __init__(self, dt: float, hold_s: float) -> None:
        self.dt, self.hold_s = dt, hold_s
        self.vehicle: dict[int, list[Interval]] = {}
        self.gamma: dict[int, list[Interval]] = {}
        # vid -> sim time its token came back: a restarted agent re-initialises its path
        # variable (a jump no rate bound covers), so its virtual point is unknown until a
        # PathInfo sent after that time arrives
        self.rejoined: dict[int, float] = {}

    def gone(self, vid: int, t_new: float) -> None:
        """vid's token was lost; t_new: the newest Clock time received here."""
        for table, start in ((self.vehicle, t_new + 2 * self.dt + self.hold_s),
                             (self.gamma, t_new + 2 * self.dt)):
            spans = table.setdefault(vid, [])
            if not spans or math.isfinite(spans[-1][1]):  # not already open
                spans.append((start, math.inf))

    def back(self, vid: int, t_new: float) -> None:
        """vid's token came back (a restarted agent); t_new as in `gone`."""
        end = t_new - self.dt
        self.rejoined[vid] = end
        for table in (self.vehicle, self.gamma):
            spans = table.get(vid, [])
            if spans and not math.isfinite(spans[-1][1]):
                start = spans.pop()[0]
                if end > start:
                    spans.append((start, end))

    def prune(self, vid: int, t_heard: float) -> None:
        """Forget the intervals that end before vid's newest PathInfo (sent at t_heard), and
        that its path variable is unknown once it was sent after its agent came back."""
        if t_heard >= self.rejoined.get(vid, math.inf):
            del self.rejoined[vid]
        for table in (self.vehicle, self.gamma):
            if vid in table:
                table[vid] = [s for s in table[vid] if s[1] > t_heard]


def still_time(spans: list[Interval], t0: float, t1: float) -> float:
    """How much of [t0, t1] the intervals cover (they do not overlap)."""
    return sum(max(0.0, min(b, t1) - max(a, t0)) for a, b in spans)
