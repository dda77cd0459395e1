"""Which MAVLink system is which fleet member. Pure.

Every vehicle and every target of the scenario is one system, component 1. A vehicle's sysid is
`sysid` from the scenario (default: its id); a target's is its `sysid`, default 100 + its id,
so that target 1 and vehicle 1 do not collide. Types: auv -> MAV_TYPE_SUBMARINE (12),
vessel -> MAV_TYPE_SURFACE_BOAT (11), road -> MAV_TYPE_GROUND_ROVER (10); a target's `type`
defaults to vessel.
A system's home (HOME_POSITION) is its `start` in the scenario.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from shoal.errors import ScenarioError

MAV_TYPE = {"auv": 12, "vessel": 11, "road": 10}  # SUBMARINE, SURFACE_BOAT, GROUND_ROVER
TARGET_SYSID_OFFSET = 100
COMPONENT = 1


@dataclass(frozen=True)
class System:
    sysid: int
    kind: str  # "vehicle" | "target"
    ident: int  # vehicle or target id in the fleet's key space
    mav_type: int
    model: str = "unicycle"
    home: tuple[float, float] | None = None  # the scenario's start (x east, y north), m

    @property
    def name(self) -> str:
        return f"{self.kind} {self.ident}"


def mav_type_for(vehicle_type: str, key: str = "type") -> int:
    try:
        return MAV_TYPE[vehicle_type]
    except KeyError:
        raise ScenarioError(key, f"expected one of {sorted(MAV_TYPE)}, got {vehicle_type!r}") \
            from None


def _sysid(value: Any, key: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 254:
        raise ScenarioError(key, f"MAVLink system id must be an integer in 1..254, got {value!r}")
    return value


def _home(start: Any) -> tuple[float, float] | None:
    if isinstance(start, list | tuple) and len(start) >= 2:
        return float(start[0]), float(start[1])
    return None


def systems_from_scenario(scenario: dict[str, Any]) -> list[System]:
    """One System per vehicle and target; raises ScenarioError on bad or duplicate sysids."""
    out: list[System] = []
    for i, v in enumerate(scenario.get("vehicles", [])):
        vid = int(v.get("id", i + 1))
        out.append(System(_sysid(v.get("sysid", vid), f"vehicles[{i}].sysid"), "vehicle", vid,
                          mav_type_for(v.get("type", "auv"), f"vehicles[{i}].type"),
                          v.get("model", "unicycle"), _home(v.get("start"))))
    for i, t in enumerate(scenario.get("targets", [])):
        tid = int(t.get("id", i + 1))
        out.append(System(_sysid(t.get("sysid", TARGET_SYSID_OFFSET + tid),
                                 f"targets[{i}].sysid"),
                          "target", tid, mav_type_for(t.get("type", "vessel"),
                                                      f"targets[{i}].type"),
                          home=_home(t.get("start"))))
    seen: dict[int, System] = {}
    for s in out:
        if s.sysid in seen:
            raise ScenarioError("sysid", f"{s.name} and {seen[s.sysid].name} share MAVLink "
                                         f"system id {s.sysid}")
        seen[s.sysid] = s
    return out
