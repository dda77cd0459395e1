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
import json
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgpack
import numpy as np

from proto import (
    SCHEMA_VERSION,
    Clock,
    Command,
    Diagnostics,
    Event,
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
        Event: lambda: Event(t=0.1, level="info", source="fuzz", text="fuzz"),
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
    """A clock subscriber that appends each newer valid tick (the fuzzer's own garbage and the
    flood's stale Clocks are ignored)."""
    from proto import DecodeError, decode

    def _cb(key: str, payload: bytes) -> None:
        try:
            tick = decode(payload, Clock).tick
        except DecodeError:
            return
        if not ticks or tick > ticks[-1]:
            ticks.append(tick)

    return _cb


# --- unpaced flood (benchmarks/flood.py, tests/test_flood_e2e.py; docs/faults.md) ---

FLOOD_POOL = 64  # payloads prepared per key before the flood (the flood then only puts)


def valid_looking(target: Target, fleet_ids: list[int]) -> bytes:
    """A payload that decodes as the key's kind but that its receivers refuse by their own
    rule, counted per process as `rejected` (or, where the rule makes it harmless, used):
    a Clock or Priorities of t = 0 (stale once the run is under way), a Command or PathInfo
    whose id is not the key's vehicle (foreign), an unknown FleetControl action, an empty
    TickRecord of tick 0, an Event (recorded: that is what events are for)."""
    other = next((v for v in fleet_ids if v != target.ident), target.ident + 1)
    kind = target.kind
    if kind is Clock:
        states = [VehicleState(id=v, tick=0, t=0.0, pose=[0.0, 0.0, 0.0], vel=[0.0, 0.0])
                  for v in fleet_ids]
        return encode(Clock(tick=0, t=0.0, dt=0.1, states=states))
    if kind is Command:
        return encode(Command(id=other, tick=1, u=[0.0, 0.0]))
    if kind is PathInfo:
        return encode(PathInfo(id=other, t=0.1, gamma=0.0, gamma_dot=0.0, pose=[0.0, 0.0, 0.0],
                               u=[0.0, 0.0]))
    if kind is Priorities:
        return encode(Priorities(t=0.0, priorities={str(v): 1 for v in fleet_ids}))
    if kind is FleetControl:
        return encode(FleetControl(action="flood", source="flood"))
    if kind is TickRecord:
        return encode(TickRecord(tick=0, t=0.0))
    if kind is Event:
        return encode(Event(t=0.0, level="info", source="flood", text="flood"))
    raise ValueError(f"no valid-looking {kind.__name__}")


def flood_targets(keys: Keys, vehicle_ids: list[int], priorities: bool = False) -> list[Target]:
    """Every key a fleet user may put on in the peer topology that a fleet process listens to:
    the fuzzer's targets, the progress Clock, the TickRecord and events (the recorder's)."""
    out = fleet_targets(keys, vehicle_ids, priorities=priorities)
    have = {t.key for t in out}
    for key, kind in ((keys.progress, Clock), (keys.record, TickRecord), (keys.events, Event)):
        if key not in have:
            out.append(Target(key, kind, 1))
    return out


def flood_pool(targets: list[Target], fleet_ids: list[int], seed: int = 0,
               size: int = FLOOD_POOL) -> dict[str, list[bytes]]:
    """Per key `size` payloads: every other one valid-looking, the rest malformed of every
    family (`bad_payloads`)."""
    rng = np.random.default_rng(seed)
    pool: dict[str, list[bytes]] = {}
    for t in targets:
        bad = bad_payloads(t.kind, rng, t.ident)
        good = valid_looking(t, fleet_ids)
        pool[t.key] = [good if i % 2 == 0 else next(bad)[1] for i in range(size)]
    return pool


def flood(publish: Callable[[str, bytes], None], pool: dict[str, list[bytes]],
          seconds: float, rate: float | None = None,
          stop: Callable[[], bool] | None = None) -> dict[str, Any]:
    """Put the pool's payloads round-robin over the keys, unpaced (no wait for the fleet), for
    `seconds` of wall time, or until stop(). `rate` (messages/s): at most that many, in
    batches of one message per key; None: as fast as the puts go. Returns per-key counts, the
    wall time and the rate reached."""
    keys = list(pool)
    sent = dict.fromkeys(keys, 0)
    t0 = time.perf_counter()
    end = t0 + seconds
    n = 0
    i = 0
    while (now := time.perf_counter()) < end and not (stop is not None and stop()):
        if rate is not None and n >= (now - t0) * rate:
            time.sleep(min(len(keys) / rate, end - now))  # ahead of the rate: let it catch up
            continue
        for key in keys:
            publish(key, pool[key][i % len(pool[key])])
            sent[key] += 1
        n += len(keys)
        i += 1
    took = time.perf_counter() - t0
    return {"sent": sent, "total": n, "seconds": took, "rate_per_s": n / took if took else 0.0}


ARRIVAL_TERMS = ("delivered", "undecodable", "malformed_before_decode", "inbox_dropped",
                 "left_at_stop")


def accounts(stats_dir: Path) -> dict[str, dict[str, Any]]:
    """Per process (stats file name) of a run: its messages arrived, used, dropped by cause,
    and whether every arrival is accounted (`balanced`: arrived = the sum of ARRIVAL_TERMS,
    each counted where it happened, shoal/runtime/node.py)."""
    out: dict[str, dict[str, Any]] = {}
    for path in sorted(Path(stats_dir).glob("*.json")):
        s = json.loads(path.read_text())
        if "arrived" not in s:
            continue  # the launcher: no Node
        total = {k: sum(s.get(k, {}).values()) for k in ("arrived", *ARRIVAL_TERMS)}
        rejected = sum(n for by_cls in s.get("rejected", {}).values() for n in by_cls.values())
        out[path.stem] = {
            **total, "rejected": rejected, "used": total["delivered"] - rejected,
            "dropped": total["arrived"] - total["delivered"] + rejected,
            "balanced": total["arrived"] == sum(total[k] for k in ARRIVAL_TERMS),
            "by_class": {k: s.get(k, {}) for k in ("arrived", *ARRIVAL_TERMS)},
            "rejected_by_reason": s.get("rejected", {}),
            "published": s.get("published", {}),
        }
    return out


def two_vehicle_scenario(source: Path, dest: Path) -> Path:
    """`source` with only its first two vehicles (a fleet of 5 processes and the launcher)."""
    import tomllib

    import tomli_w

    sc = tomllib.loads(Path(source).read_text())
    sc["vehicles"] = sc["vehicles"][:2]
    dest.write_text(tomli_w.dumps(sc))
    return dest


def subscriptions(keys: Keys, gate: bool, paths: bool,
                  vehicle_ids: list[int]) -> dict[str, list[str]]:
    """The key expressions each role subscribes to (docs/protocol.md): `gate` the scenario's
    priorities gate (the supervisor then follows the TickRecord, else the progress Clock),
    `paths` whether the agents' controllers hear every vehicle's PathInfo; the world hears
    the cmd key of each of `vehicle_ids`."""
    return {"world": [*(keys.cmd(v) for v in vehicle_ids), keys.control],
            "agent": [keys.clock, keys.priorities] + ([keys.path("*")] if paths else []),
            "supervisor": [keys.record if gate else keys.progress],
            "recorder": [keys.record, keys.priorities, keys.control, keys.events]}
