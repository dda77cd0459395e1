"""Fault schedules: `[[faults]]` tables and `shoal run --fault`, validated and planned.

Pure logic (docs/faults.md): `faults_from_scenario` validates the tables, `link_overrides` turns
link faults into `network.overrides` entries (shoal/net/links.py applies them in the agents),
and `Schedule` turns process faults into timed actions for the launcher (sim time):

    kill      SIGKILL `process` at `at`; restarted `restart_after` s later if [restart] allows
    freeze    SIGSTOP `process` at `at`, SIGCONT `duration` s later
    partition cut every link between `groups` (lists of vehicle ids) for [at, at + duration)
    target_link  cut the target links of `vehicles` (default all) for [at, at + duration)
    loss      replace the loss model of `links` (fnmatch patterns, default all) for the interval
    router_link  cut the link between the two routers (`shoal run --routers 2`) for
              [at, at + duration)

A router (`router`, `router-2`) may be killed, never frozen; it is always restarted, and its
`restart_after` is wall time (the launcher, a client of the routers, sees no clock while one
is down; docs/deployment.md, "Losing a router").
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from typing import Any

from shoal.checks import number
from shoal.errors import ScenarioError

KINDS = ("kill", "freeze", "partition", "target_link", "loss", "router_link")
KEYS = {
    "kill": {"kind", "process", "at", "restart_after"},
    "freeze": {"kind", "process", "at", "duration"},
    "partition": {"kind", "at", "duration", "groups"},
    "target_link": {"kind", "at", "duration", "vehicles"},
    "loss": {"kind", "at", "duration", "links", "loss"},
    "router_link": {"kind", "at", "duration"},
}
CUT = {"model": "bernoulli", "p": 1.0}
RESTART_ROLES = ("agent", "supervisor", "recorder", "bridge")
ROUTERS = ("router", "router-2")  # killed and always restarted (never by the [restart] policy)
LAUNCHER_KINDS = ("kill", "freeze", "router_link")  # carried out by the launcher
# an agent stops after this many wall s without the world's liveliness token while it has a
# router (agents/process.py WORLD_GONE_GRACE_S): a router link cut that long ends the far half
AGENT_WORLD_GRACE_S = 5.0


@dataclass(frozen=True)
class Fault:
    kind: str
    at: float
    process: str = ""  # kill / freeze: "agent-2", "supervisor", "recorder", "bridge"
    duration: float = 0.0
    restart_after: float | None = None  # kill: None = the [restart] delay_s
    links: tuple[str, ...] = ()
    loss: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"kind": self.kind, "at": self.at}
        if self.process:
            d["process"] = self.process
        if self.kind != "kill":
            d["duration"] = self.duration
        elif self.restart_after is not None:
            d["restart_after"] = self.restart_after
        if self.links:
            d["links"] = list(self.links)
        if self.loss:
            d["loss"] = self.loss
        return d


def _number(key: str, v: Any, lo: float = 0.0) -> float:
    """Times and durations of a fault table: >= 0 unless said otherwise."""
    return number(key, v, lo)


def _process(key: str, v: Any, ids: list[int], kind: str) -> str:
    if not isinstance(v, str):
        raise ScenarioError(key, "expected a process name like \"agent-2\" or \"supervisor\"")
    if v == "world":
        raise ScenarioError(key, "the world owns the clock and cannot be killed or frozen")
    if v in ("supervisor", "recorder", "bridge"):
        return v
    if v in ROUTERS:
        if kind != "kill":
            raise ScenarioError(key, f"a router can be killed (and is restarted), not {kind}")
        return v
    role, _, ident = v.partition("-")
    if role != "agent" or not ident.isdigit():
        raise ScenarioError(key, f"unknown process {v!r}: expected agent-<id>, supervisor, "
                                 "recorder, bridge, router or router-2")
    if int(ident) not in ids:
        raise ScenarioError(key, f"no vehicle {ident} in the scenario (ids {ids})")
    return v


def _vehicle_list(key: str, v: Any, ids: list[int]) -> list[int]:
    if not isinstance(v, list) or not all(isinstance(i, int) and not isinstance(i, bool)
                                          for i in v):
        raise ScenarioError(key, "expected a list of vehicle ids")
    for i in v:
        if i not in ids:
            raise ScenarioError(key, f"no vehicle {i} in the scenario (ids {ids})")
    return list(v)


def parse_fault(table: Any, key: str, ids: list[int]) -> Fault:
    """One [[faults]] table -> Fault; ScenarioError naming the key on any problem."""
    from shoal.net.links import validate_loss

    if not isinstance(table, dict):
        raise ScenarioError(key, "expected a table")
    kind = table.get("kind")
    if kind not in KINDS:
        raise ScenarioError(f"{key}.kind", f"expected one of {', '.join(KINDS)}, got {kind!r}")
    for name in table:
        if name not in KEYS[kind]:
            raise ScenarioError(f"{key}.{name}", f"unknown key for a {kind} fault")
    if "at" not in table:
        raise ScenarioError(f"{key}.at", "missing: the sim time (s) of the fault")
    at = _number(f"{key}.at", table["at"])
    if kind == "kill":
        if "process" not in table:
            raise ScenarioError(f"{key}.process", "missing")
        ra = table.get("restart_after")
        process = _process(f"{key}.process", table["process"], ids, kind)
        ra = None if ra is None else _number(f"{key}.restart_after", ra)
        return Fault(kind, at, process, restart_after=ra)
    if "duration" not in table:
        raise ScenarioError(f"{key}.duration", "missing: how long the fault lasts (s)")
    duration = _number(f"{key}.duration", table["duration"])
    if duration <= 0:
        raise ScenarioError(f"{key}.duration", "must be positive")
    if kind == "router_link":
        if duration >= AGENT_WORLD_GRACE_S:
            raise ScenarioError(f"{key}.duration", f"a cut of {duration:g} s ends the fleet: "
                                "the vehicles on router-2 still have their router and stop "
                                f"{AGENT_WORLD_GRACE_S:g} s after losing the world's token "
                                "(docs/deployment.md)")
        return Fault(kind, at, process="router-2", duration=duration)
    if kind == "freeze":
        if "process" not in table:
            raise ScenarioError(f"{key}.process", "missing")
        return Fault(kind, at, _process(f"{key}.process", table["process"], ids, kind),
                     duration=duration)
    if kind == "partition":
        groups = table.get("groups")
        if not isinstance(groups, list) or len(groups) < 2:
            raise ScenarioError(f"{key}.groups", "expected at least two lists of vehicle ids, "
                                                 "e.g. [[1, 2], [3]]")
        members = [_vehicle_list(f"{key}.groups[{g}]", grp, ids) for g, grp in enumerate(groups)]
        flat = [i for grp in members for i in grp]
        if len(flat) != len(set(flat)):
            raise ScenarioError(f"{key}.groups", "a vehicle is in more than one group")
        links = tuple(f"vehicle{a}->vehicle{b}" for ga in members for gb in members
                      if ga is not gb for a in ga for b in gb)
        return Fault(kind, at, duration=duration, links=links, loss=dict(CUT))
    if kind == "target_link":
        vehicles = _vehicle_list(f"{key}.vehicles", table.get("vehicles", ids), ids)
        return Fault(kind, at, duration=duration, loss=dict(CUT),
                     links=tuple(f"target*->vehicle{i}" for i in vehicles))
    links = table.get("links", ["*"])
    if not isinstance(links, list) or not links or not all(isinstance(s, str) for s in links):
        raise ScenarioError(f"{key}.links", "expected a list of link-name patterns")
    if "loss" not in table:
        raise ScenarioError(f"{key}.loss", "missing: the loss model during the fault")
    validate_loss(table["loss"], f"{key}.loss")
    return Fault(kind, at, duration=duration, links=tuple(links), loss=dict(table["loss"]))


def faults_from_scenario(scenario: dict[str, Any]) -> list[Fault]:
    ids = [v["id"] for v in scenario["vehicles"]]
    _number("restart.delay_s", scenario["restart"]["delay_s"])
    return [parse_fault(t, f"faults[{i}]", ids) for i, t in enumerate(scenario.get("faults", []))]


def parse_cli_fault(text: str) -> dict[str, Any]:
    """`--fault '{kind="kill", process="agent-2", at=30}'`: an inline TOML table
    (the braces may be left out)."""
    body = text.strip()
    if not body.startswith("{"):
        body = "{" + body + "}"
    try:
        return tomllib.loads(f"fault = {body}")["fault"]
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("--fault", f"expected an inline table like "
                                       f"'kind=\"kill\", process=\"agent-2\", at=30': {exc}") \
            from None


def link_overrides(faults: list[Fault]) -> list[dict[str, Any]]:
    """network.overrides entries for the link faults (by send time, as links.py applies)."""
    return [{"start": f.at, "end": f.at + f.duration, "links": list(f.links), "loss": f.loss}
            for f in faults if f.kind in ("partition", "target_link", "loss")]


def restart_policy(scenario: dict[str, Any], role: str) -> bool:
    return role in RESTART_ROLES and bool(scenario["restart"].get(role, False))


@dataclass(order=True)
class Action:
    t: float
    seq: int
    what: str = field(compare=False)  # kill | restart | stop | cont | cut | mend
    process: str = field(compare=False)
    delay: float = field(default=0.0, compare=False)  # a router's kill: wall s to its restart


class Schedule:
    """Process faults as timed actions. `due(t)` pops every action whose time has come."""

    def __init__(self, faults: list[Fault], scenario: dict[str, Any]) -> None:
        self.actions: list[Action] = []
        delay = float(scenario["restart"]["delay_s"])
        for f in faults:
            if f.kind == "kill" and f.process in ROUTERS:
                self._add(f.at, "kill", f.process,
                          delay if f.restart_after is None else f.restart_after)
            elif f.kind == "kill":
                self._add(f.at, "kill", f.process)
                if restart_policy(scenario, f.process.split("-")[0]):
                    self._add(f.at + (delay if f.restart_after is None else f.restart_after),
                              "restart", f.process)
            elif f.kind == "freeze":
                self._add(f.at, "stop", f.process)
                self._add(f.at + f.duration, "cont", f.process)
            elif f.kind == "router_link":
                self._add(f.at, "cut", f.process)
                self._add(f.at + f.duration, "mend", f.process)
        self.actions.sort()

    def _add(self, t: float, what: str, process: str, delay: float = 0.0) -> None:
        self.actions.append(Action(t, len(self.actions), what, process, delay))

    def due(self, t: float) -> list[Action]:
        out = []
        while self.actions and self.actions[0].t <= t + 1e-9:
            out.append(self.actions.pop(0))
        return out
