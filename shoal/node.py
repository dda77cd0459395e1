"""What every Shoal process shares: its arguments, its bus, message counters, stop signal,
and the stats/series files it leaves in RUN_DIR for the summary."""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from proto import DecodeError, Keys, Message, decode, encode, key_class
from shoal import scenario as scenario_mod
from shoal.transport import ZenohBus, add_zenoh_arguments, options_from_args

INCARNATION_ENV = "SHOAL_INCARNATION"  # set by the launcher: 1, 2, ... for restarts


def add_node_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--run", required=True, help="run id (the key space shoal/<run>/...)")
    parser.add_argument("--scenario", required=True, help="resolved scenario TOML")
    parser.add_argument("--run-dir", default=None,
                        help="directory for this process's stats and series files")
    add_zenoh_arguments(parser)


# Streams the lockstep loop depends on use BLOCK congestion control; telemetry (diagnostics,
# events) uses DROP, so that two processes flooding each other cannot block each other's puts.
BLOCKING_CLASSES = frozenset({"clock", "state", "cmd", "path", "target", "obstacles",
                              "priorities", "control"})


def must_not_drop(key: str) -> bool:
    return key_class(key) in BLOCKING_CLASSES


class Counters:
    """Messages published, received and dropped as malformed, per key class. Malformed
    payloads are logged at most once per key per second."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.published: dict[str, int] = defaultdict(int)
        self.received: dict[str, int] = defaultdict(int)
        self.malformed: dict[str, int] = defaultdict(int)
        self._last_log: dict[str, float] = {}
        self._lock = threading.Lock()

    def malformed_message(self, key: str, err: Exception) -> None:
        cls = key_class(key)
        with self._lock:
            self.malformed[cls] += 1
            now = time.monotonic()
            if now - self._last_log.get(key, -10.0) >= 1.0:
                self._last_log[key] = now
                print(f"{self.name}: dropped malformed message on {key}: {err}",
                      file=sys.stderr, flush=True)

    def as_dict(self) -> dict[str, Any]:
        return {"published": dict(self.published), "received": dict(self.received),
                "malformed_dropped": dict(self.malformed)}


class Node:
    """A process's connection to the fleet: bus + keys + counters + stop event."""

    def __init__(self, role: str, ident: int, args: argparse.Namespace) -> None:
        self.role, self.ident = role, ident
        self.name = f"{role}" + (f"-{ident}" if ident else "")
        # a process restarted by the launcher (docs/faults.md) writes its own files
        self.incarnation = int(os.environ.get(INCARNATION_ENV, "0") or 0)
        self.out_name = self.name + (f"@{self.incarnation}" if self.incarnation else "")
        self.scenario = scenario_mod.load(args.scenario, features=False)
        self.keys = Keys(args.run)
        self.run_dir = Path(args.run_dir) if args.run_dir else None
        self.counters = Counters(self.name)
        self.stop = threading.Event()
        self.bus = ZenohBus(options_from_args(args), block=must_not_drop)
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, lambda *_: self.stop.set())

    def publish(self, key: str, msg: Message) -> None:
        self.bus.publish(key, encode(msg))
        self.counters.published[key_class(key)] += 1

    def receive(self, key: str, payload: bytes, expected: type[Message] | None) -> Any:
        """Decode `payload`; on failure count it as malformed and return None."""
        self.counters.received[key_class(key)] += 1
        try:
            return decode(payload, expected)
        except DecodeError as err:
            self.counters.malformed_message(key, err)
            return None

    def subscribe(self, key_expr: str, expected: type[Message] | None, handler: Any) -> None:
        """handler(key, msg) for each valid message on key_expr."""

        def _cb(key: str, payload: bytes) -> None:
            msg = self.receive(key, payload, expected)
            if msg is not None:
                handler(key, msg)

        self.bus.subscribe(key_expr, _cb)

    def announce(self) -> None:
        """Declare this process alive (after its subscriptions exist)."""
        self.bus.token(self.keys.alive(self.role, self.ident))

    def write_outputs(self, series: dict[str, np.ndarray] | None = None,
                      extra: dict[str, Any] | None = None) -> None:
        if self.run_dir is None:
            return
        (self.run_dir / "stats").mkdir(parents=True, exist_ok=True)
        stats = {"role": self.role, "id": self.ident, "incarnation": self.incarnation,
                 "cpu_s": time.process_time(),
                 **self.counters.as_dict(), **(extra or {})}
        (self.run_dir / "stats" / f"{self.out_name}.json").write_text(
            json.dumps(stats, indent=1, default=json_default))
        if series is not None:
            (self.run_dir / "series").mkdir(parents=True, exist_ok=True)
            np.savez(self.run_dir / "series" / f"{self.out_name}.npz", **series)

    def close(self) -> None:
        self.bus.close()


class SeriesLog:
    """Append-only per-step records turned into arrays at exit (numeric keys only)."""

    def __init__(self) -> None:
        self.rows: list[dict[str, Any]] = []

    def append(self, **row: Any) -> None:
        self.rows.append(row)

    def arrays(self) -> dict[str, np.ndarray]:
        keys: dict[str, None] = {}
        for r in self.rows:
            keys.update(dict.fromkeys(r))
        out = {}
        for k in keys:
            vals = [r.get(k) for r in self.rows]
            sample = next((v for v in vals if v is not None), None)
            if isinstance(sample, str):
                out[k] = np.array(["" if v is None else v for v in vals])
            elif isinstance(sample, (list, tuple, np.ndarray)):
                width = len(sample)
                out[k] = np.array([np.full(width, np.nan) if v is None else np.asarray(v, float)
                                   for v in vals])
            else:
                out[k] = np.array([np.nan if v is None else float(v) for v in vals])
        return out


def json_default(x: Any) -> Any:
    """numpy scalars and arrays in stats become plain JSON numbers and lists."""
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"{type(x).__name__} is not JSON serializable")
