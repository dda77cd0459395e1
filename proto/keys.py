"""The key space of one run. Every key a Shoal process uses is built here (docs/protocol.md).

    shoal/<run>/clock                          world -> all      Clock (tick, sim time, the
                                                                 tick's VehicleStates, target
                                                                 reports, detections)
    shoal/<run>/vehicle/<id>/cmd               agent -> world    Command (tagged with the tick,
                                                                 with the step's Diagnostics
                                                                 and PathInfo copy)
    shoal/<run>/world/record                   world -> recorder, supervisor TickRecord (the
                                                                 tick's Clock and Commands)
    shoal/<run>/world/progress                 world -> launcher Clock without measurements,
                                                                 at most every PROGRESS_S wall
    shoal/<run>/vehicle/<id>/path              agent -> agents   PathInfo (gamma, pose, control)
    shoal/<run>/supervisor/priorities          supervisor -> agents Priorities
    shoal/<run>/control                        bridge/launcher -> world FleetControl (pause, stop)
    shoal/<run>/events                         any -> recorder   Event (log lines for people)
    shoal/<run>/alive/<role>/<id>              liveliness tokens
"""

from __future__ import annotations

from dataclasses import dataclass

KEY_CLASSES = ("clock", "cmd", "path", "priorities", "control", "events", "world", "other")


@dataclass(frozen=True)
class Keys:
    """Builds the keys of run `run`."""

    run: str

    @property
    def root(self) -> str:
        return f"shoal/{self.run}"

    @property
    def clock(self) -> str:
        return f"shoal/{self.run}/clock"


    @property
    def record(self) -> str:
        return f"shoal/{self.run}/world/record"

    @property
    def progress(self) -> str:
        return f"shoal/{self.run}/world/progress"

    def cmd(self, vid: int | str) -> str:
        return f"shoal/{self.run}/vehicle/{vid}/cmd"

    def path(self, vid: int | str) -> str:
        return f"shoal/{self.run}/vehicle/{vid}/path"



    @property
    def priorities(self) -> str:
        return f"shoal/{self.run}/supervisor/priorities"

    @property
    def control(self) -> str:
        return f"shoal/{self.run}/control"

    @property
    def events(self) -> str:
        return f"shoal/{self.run}/events"

    def alive(self, role: str, ident: int | str = 0) -> str:
        return f"shoal/{self.run}/alive/{role}/{ident}"

    @property
    def alive_all(self) -> str:
        return f"shoal/{self.run}/alive/**"


def key_class(key: str) -> str:
    """The class of a key, for counting messages by kind ('clock', 'cmd', 'path', ...)."""
    parts = key.split("/")
    if len(parts) < 3:
        return "other"
    rest = parts[2:]
    if rest[0] == "vehicle" and len(rest) >= 3:
        kind = rest[2]
        return kind if kind in KEY_CLASSES else "other"
    if rest[0] == "supervisor":
        return "priorities"
    return rest[0] if rest[0] in KEY_CLASSES else "other"


def vehicle_id_of(key: str) -> int | None:
    """The vehicle id in `shoal/<run>/vehicle/<id>/...`, or None."""
    parts = key.split("/")
    if len(parts) >= 4 and parts[2] == "vehicle":
        try:
            return int(parts[3])
        except ValueError:
            return None
    return None
