"""Live fuzzing of the fleet's keys: bad payloads of every family on every subscribed key.

`bad_payloads(kind, rng)` yields payloads that `proto.decode(payload, expected)` must reject,
in rotating families: random bytes, truncated msgpack, type confusion, NaN, infinities, huge
arrays, wrong ids, old schema versions, a valid message of another kind. `fleet_targets` lists
the keys the fleet's processes subscribe to with how many of them (recorder aside) decode each,
so a live run can check that every bad message was counted. Used by tests/test_fuzz_e2e.py
and benchmarks/fuzz.py.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import msgpack
import numpy as np

from proto import (
    SCHEMA_VERSION,
    Clock,
    Command,
    Diagnostics,
    FleetControl,
    Keys,
    Message,
    Obstacles,
    PathInfo,
    Priorities,
    TargetState,
    TickRecord,
    VehicleState,
    encode,
)

FAMILIES = ("random_bytes", "truncated", "type_confused", "nan", "inf", "huge_array",
            "wrong_id", "old_schema", "wrong_kind")


def template(kind: type[Message], ident: int = 1) -> Message:
    """A valid message of each fuzzed kind (the fuzzer mutates its fields)."""
    return {
        Clock: lambda: Clock(tick=1, t=0.1, dt=0.1),
        VehicleState: lambda: VehicleState(id=ident, tick=1, t=0.1, pose=[0.0, 0.0, 0.0],
                                           vel=[0.0, 0.0]),
        Command: lambda: Command(id=ident, tick=1, u=[0.0, 0.0]),
        PathInfo: lambda: PathInfo(id=ident, t=0.1, gamma=0.0, gamma_dot=0.0,
                                   pose=[0.0, 0.0, 0.0], u=[0.0, 0.0]),
        Diagnostics: lambda: Diagnostics(id=ident, tick=1, t=0.1),
        TargetState: lambda: TargetState(id=ident, t=0.1, pose=[0.0, 0.0, 0.0]),
        Obstacles: lambda: Obstacles(t=0.1, ids=[1], corners=[[0.0, 0.0]] * 4, observer=ident),
        Priorities: lambda: Priorities(t=0.1, priorities={"1": 1}),
        FleetControl: lambda: FleetControl(action="pause", source="fuzz"),
        TickRecord: lambda: TickRecord(tick=1, t=0.1, keys=["shoal/fuzz/clock"],
                                       payloads=[encode(Clock(tick=1, t=0.1, dt=0.1))]),
    }[kind]()


def _raw(msg: Message) -> dict[str, Any]:
    d = msg.to_dict()
    d["v"], d["k"] = SCHEMA_VERSION, msg.KIND
    return d


def _first(d: dict[str, Any], types: tuple[type, ...]) -> str | None:
    return next((k for k, v in d.items() if k not in ("v", "k") and isinstance(v, types)
                 and not isinstance(v, bool)), None)


def mutate(family: str, msg: Message, rng: np.random.Generator) -> bytes:
    """One bad payload of `family` built from the valid `msg`."""
    d = _raw(msg)
    if family == "random_bytes":
        return bytes(rng.integers(0, 256, int(rng.integers(1, 64)), dtype=np.uint8))
    if family == "truncated":
        good = encode(msg)
        return good[:int(rng.integers(1, len(good)))]
    if family == "type_confused":
        key = next(k for k in d if k not in ("v", "k"))
        d[key] = [{"x": 1}] if not isinstance(d[key], list) else "not-a-list"
    elif family in ("nan", "inf"):
        key = _first(d, (float,)) or _first(d, (list,))
        bad = float("nan") if family == "nan" else float(rng.choice([np.inf, -np.inf]))
        if isinstance(d.get(key), list) and d[key] and isinstance(d[key][0], float):
            d[key] = [bad] + d[key][1:]
        elif isinstance(d.get(key), float):
            d[key] = bad
        else:
            d[_first(d, (str,)) or "t"] = bad  # a number where a string/other is expected
    elif family == "huge_array":
        key = _first(d, (list, dict)) or _first(d, (str,)) or _first(d, (float, int))
        d[key] = [0.0] * 5000 if not isinstance(d[key], str) else "x" * 5000
    elif family == "wrong_id":
        if "id" in d:
            d["id"] = int(rng.choice([0, -3, 70000]))
        elif "observer" in d:
            d["observer"] = -1
        elif "tick" in d:
            d["tick"] = -1
        elif "priorities" in d:
            d["priorities"] = {"1": 2**40}
        else:
            d["action"] = 12345
    elif family == "old_schema":
        d["v"] = int(rng.choice([0, SCHEMA_VERSION - 1, SCHEMA_VERSION + 1]))
        if d["v"] == SCHEMA_VERSION:
            d["v"] = 0
    elif family == "wrong_kind":
        d["k"] = "event" if msg.KIND != "event" else "cmd"
    return msgpack.packb(d, use_bin_type=True)


def bad_payloads(kind: type[Message], rng: np.random.Generator,
                 ident: int = 1) -> Iterator[tuple[str, bytes]]:
    """(family, payload) forever, families in rotation."""
    msg = template(kind, ident)
    for family in itertools.cycle(FAMILIES):
        yield family, mutate(family, msg, rng)


@dataclass(frozen=True)
class Target:
    key: str
    kind: type[Message]
    receivers: int  # fleet processes (recorder aside) that decode this key
    ident: int = 1


def fleet_targets(keys: Keys, vehicle_ids: list[int], path_listeners: int | None = None,
                  priorities: bool = False) -> list[Target]:
    """Every key the world, agents and supervisor subscribe to (docs/protocol.md);
    path_listeners: the agents whose controller hears every PathInfo (default all);
    priorities: the scenario's `priorities` gate (the supervisor reads the world's TickRecord,
    else its progress Clock)."""
    n = len(vehicle_ids)
    listeners = n if path_listeners is None else path_listeners
    out = [Target(keys.clock, Clock, n), Target(keys.control, FleetControl, 1),
           Target(keys.priorities, Priorities, n),
           Target(keys.record if priorities else keys.progress,
                  TickRecord if priorities else Clock, 1)]
    for v in vehicle_ids:  # a Command is decoded by the world (the supervisor reads the
        # valid ones the world forwards in its TickRecord)
        out += [Target(keys.cmd(v), Command, 1, v),
                Target(keys.path(v), PathInfo, listeners, v)]
    return out


def path_listeners(scenario: dict[str, Any]) -> int:
    """The agents that subscribe to every vehicle's PathInfo (controller path_sources None)."""
    from agents.controllers import make_controller

    return sum(getattr(make_controller(v, scenario, f"vehicles[{i}]"), "path_sources", None)
               is None for i, v in enumerate(scenario["vehicles"]))


def fuzz(publish: Callable[[str, bytes], None], targets: list[Target], per_key: int,
         seed: int = 0, pace: Callable[[], None] | None = None,
         pace_every: int = 100) -> dict[str, Any]:
    """Publish `per_key` bad payloads on every target; returns counts and the time taken.
    `pace()` is called every `pace_every` rounds (e.g. wait for the fleet's next tick, so a
    flood does not outrun the receivers' queues)."""
    rng = np.random.default_rng(seed)
    gens = {t.key: bad_payloads(t.kind, rng, t.ident) for t in targets}
    sent: dict[str, int] = dict.fromkeys(gens, 0)
    t0 = time.perf_counter()
    for i in range(per_key):
        if pace is not None and i and i % pace_every == 0:
            pace()
        for t in targets:
            publish(t.key, next(gens[t.key])[1])
            sent[t.key] += 1
    return {"sent": sent, "expected_drops": sum(per_key * t.receivers for t in targets),
            "seconds": time.perf_counter() - t0}


def clock_ticks(ticks: list[int]) -> Callable[[str, bytes], None]:
    """A clock subscriber that appends valid ticks (the fuzzer's own garbage is ignored)."""
    from proto import DecodeError, decode

    def _cb(key: str, payload: bytes) -> None:
        try:
            ticks.append(decode(payload, Clock).tick)
        except DecodeError:
            pass

    return _cb
