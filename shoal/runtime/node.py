"""What every Shoal process shares: its arguments, its bus, message counters, stop signal,
its one main loop, and the stats/series files it leaves in RUN_DIR for the summary.

Threads: Zenoh calls a subscription's callback on its own network thread. Those callbacks
only count the payload, reject it before decoding when it cannot be a message (empty, not a
msgpack map, larger than the subscription's bound) and hand it over to the process's inbox
(`queue.SimpleQueue.put`: no decoding, no publishing, never blocking; one short lock for the
counts); everything else (decode, observe, step, publish) runs on the process's main thread in
`Node.run_until`, one message at a time, in arrival order.

Bounded inbox (docs/faults.md, flood): each subscription may have at most INBOX_CAP of its
messages (VEHICLE_CAP for one vehicle's own key; in bytes, 16 KiB a message) waiting; one more
is dropped and counted (`inbox_dropped`), so a flood on one key can neither grow the process's
memory nor queue the other keys' messages (the world's Clock) behind an unbounded backlog, and
a stop request is handled within a bounded time.
Every message that reaches a callback is accounted, each term counted where it happens:
`arrived` = `delivered` (handed to its handler) + `undecodable` + `malformed_before_decode` +
`inbox_dropped` + `left_at_stop` (still queued when the process wrote its counters); of the
delivered, `rejected` were decoded but refused by a handler's rule (a stale Clock, a foreign id),
the rest used.
Messages lost inside Zenoh (its queues, a closed link) never reach a callback and cannot be
counted here.
"""

from __future__ import annotations

import argparse
import gc
import heapq
import itertools
import json
import math
import os
import queue
import shutil
import signal
import sys
import threading
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgspec
import numpy as np

from proto import DecodeError, Keys, Message, decode, encode, key_class
from shoal import scenario as scenario_mod
from shoal.runtime.inbox import take
from shoal.runtime.sched import apply_realtime_scheduling
from shoal.runtime.series import SEAL_STRIDE, SeriesLog
from shoal.runtime.transport import ZenohBus, add_zenoh_arguments, options_from_args

INCARNATION_ENV = "SHOAL_INCARNATION"  # set by the launcher: 1, 2, ... for restarts


def add_node_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--run", required=True, help="run id (the key space shoal/<run>/...)")
    parser.add_argument("--scenario", required=True, help="resolved scenario TOML")
    parser.add_argument("--run-dir", default=None,
                        help="directory for this process's stats and series files")
    add_zenoh_arguments(parser)


# Streams the lockstep loop depends on use BLOCK congestion control; telemetry (events) uses
# DROP, so that two processes flooding each other cannot block each other's puts. The world's
# TickRecord and progress (class "world") stay DROP although records can be lost under load
# (2 of 752 at load 9, seen as missing ticks in the recording): with BLOCK, a live Foxglove
# bridge attached after another one was SIGKILLed missed the paused Clocks in 1 of 4 runs
# (tests/test_foxglove_live.py), against 0 of 6 with DROP.
BLOCKING_CLASSES = frozenset({"clock", "cmd", "path", "priorities", "control"})

# Messages of one subscription that may wait in the inbox. Lower bound: the honest burst of one
# subscription, at most one message per vehicle and tick (path/*: N, 2N a tick late), far below
# this for the fleets Shoal runs (<= 50 vehicles), plus what a flood brings while the process is
# descheduled. Upper bound: an honest message queued behind full inboxes waits S x INBOX_CAP x c
# (S flooded subscriptions, c the main loop's cost per flood message, measured 2-4 us): with
# S = 3, 12 ms, well inside one control period (docs/faults.md, flood).
INBOX_CAP = 1024
# Bytes of one subscription that may wait: its cap in messages of 16 KiB, over three times a
# 50-vehicle Clock (4.7 kB) and ten times a Command with 50 active rows (1.5 kB); the inbox of a
# process then holds at most 16 KiB per message its subscriptions may queue, whatever the
# flood's sizes.
MESSAGE_BYTES = 16 * 1024
# The cap of a subscription to one vehicle's own key (the world's cmd/<id>): its honest traffic
# is one message per tick (two with a late one), and a message is of use only for its tick, so
# 64 queued are 32 or more ticks behind and late anyway; a flood on that key waits behind at
# most 64 of them (docs/faults.md, flood).
VEHICLE_CAP = 64
MAX_PAYLOAD = 1 << 20  # bytes: what proto.decode accepts at most
# where a msgpack map's first key starts, by its first byte (fixmap, map16, map32)
MAP_BODY = {**dict.fromkeys(range(0x80, 0x90), 1), 0xDE: 3, 0xDF: 5}


def kind_prefix(kind: type[Message]) -> bytes:
    """The bytes proto.encode writes first inside the map: the tag key "k" and the kind name
    (msgspec encodes a tagged Struct's tag before its fields)."""
    return msgspec.msgpack.encode({"k": kind.KIND})[1:]  # the map {"k": KIND} minus its header


def looks_like(payload: bytes, prefix: bytes, max_bytes: int) -> bool:
    """Cheap test before decoding (C-level bytes operations, no allocation): at most max_bytes,
    a msgpack map whose first entry is the expected kind's tag as proto.encode writes it."""
    if not payload or len(payload) > max_bytes:
        return False
    start = MAP_BODY.get(payload[0])
    return start is not None and payload.startswith(prefix, start)


def must_not_drop(key: str) -> bool:
    return key_class(key) in BLOCKING_CLASSES


class Counters:
    """Messages published, received and dropped, per key class. Malformed payloads are logged
    at most once per key per second. `arrived`, `early_malformed` and `inbox_dropped` are
    written by the Zenoh callbacks (under `intake_lock`), the others by the main thread."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.published: dict[str, int] = defaultdict(int)
        self.received: dict[str, int] = defaultdict(int)
        self.malformed: dict[str, int] = defaultdict(int)
        self.arrived: dict[str, int] = defaultdict(int)
        self.early_malformed: dict[str, int] = defaultdict(int)  # rejected before decode
        self.inbox_dropped: dict[str, int] = defaultdict(int)
        self.rejected: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
        self.left_at_stop: dict[str, int] = defaultdict(int)
        self.delivered: dict[str, int] = defaultdict(int)  # arrivals handed to their handler
        self.undecodable: dict[str, int] = defaultdict(int)  # arrivals that failed decode
        self._last_log: dict[str, float] = {}
        self._lock = threading.Lock()
        self.intake_lock = threading.Lock()

    def malformed_message(self, key: str, err: Exception, count: bool = True) -> None:
        cls = key_class(key)
        with self._lock:
            if count:
                self.malformed[cls] += 1
            now = time.monotonic()
            if now - self._last_log.get(key, -10.0) >= 1.0:
                self._last_log[key] = now
                print(f"{self.name}: dropped malformed message on {key}: {err}",
                      file=sys.stderr, flush=True)

    def reject(self, key: str, reason: str) -> None:
        """A decoded message a handler refused by its rule (stale, foreign id, unknown action):
        counted per reason and key class (main thread)."""
        self.rejected[reason][key_class(key)] += 1

    def as_dict(self) -> dict[str, Any]:
        with self.intake_lock:
            early = dict(self.early_malformed)
            arrived, inbox = dict(self.arrived), dict(self.inbox_dropped)
        received, malformed = dict(self.received), dict(self.malformed)
        for cls, n in early.items():  # rejected before decode: received and malformed too
            received[cls] = received.get(cls, 0) + n
            malformed[cls] = malformed.get(cls, 0) + n
        return {"published": dict(self.published), "received": received,
                "malformed_dropped": malformed, "arrived": arrived,
                "malformed_before_decode": early, "inbox_dropped": inbox,
                "delivered": dict(self.delivered), "undecodable": dict(self.undecodable),
                "rejected": {r: dict(v) for r, v in self.rejected.items()},
                "left_at_stop": dict(self.left_at_stop)}


ALIVE = object()  # inbox marker: a liveliness change (payload = alive: bool)
RAW = object()  # inbox marker: hand the handler the payload bytes undecoded


class _Intake:
    """One subscription's share of the inbox: its key class and how many of its messages are
    queued (both sides under the counters' intake lock)."""

    __slots__ = ("cls", "queued", "queued_bytes")

    def __init__(self, cls: str) -> None:
        self.cls = cls
        self.queued = 0
        self.queued_bytes = 0


class StopEvent(threading.Event):
    """The process's stop flag; setting it (signal handler, a handler, any thread) also wakes
    the main loop. `SimpleQueue.put` is reentrant, so a signal handler may call it."""

    def __init__(self, inbox: queue.SimpleQueue) -> None:
        super().__init__()
        self._inbox = inbox

    def set(self) -> None:
        super().set()
        self._inbox.put(None)


class Node:
    """A process's connection to the fleet: bus + keys + counters + stop event + main loop."""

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
        self.inbox: queue.SimpleQueue = queue.SimpleQueue()
        self.intake_open = True  # False once the counters are final: callbacks return at once
        self.stop = StopEvent(self.inbox)
        self._timers: list[tuple[float, int, Callable[[], None]]] = []
        self._timer_seq = itertools.count()
        self.wait_timeouts: dict[str, int] = defaultdict(int)  # bounded waits that timed out
        self.received_at = 0.0  # monotonic wall time the message being handled arrived
        self.payload: Any = b""  # the raw payload of the message being handled
        self.fifo_priority: int | None = None  # `enter_realtime`
        self.bus = ZenohBus(options_from_args(args), block=must_not_drop)
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, lambda *_: self.stop.set())

    def publish(self, key: str, msg: Message) -> bytes:
        """Encode and put `msg` on `key`; returns the payload sent."""
        payload = encode(msg)
        self.bus.publish(key, payload)
        self.counters.published[key_class(key)] += 1
        return payload

    def receive(self, key: str, payload: bytes, expected: type[Message] | None) -> Any:
        """Decode `payload`; on failure count it as malformed and return None."""
        self.counters.received[key_class(key)] += 1
        try:
            return decode(payload, expected)
        except DecodeError as err:
            self.counters.malformed_message(key, err)
            return None

    def subscribe(self, key_expr: str, expected: type[Message] | None,
                  handler: Callable[[str, Any], None], max_bytes: int = MAX_PAYLOAD,
                  cap: int = INBOX_CAP, remote_only: bool = False) -> None:
        """handler(key, msg) on the main loop for each valid message on key_expr; at most
        `cap` of them queued; with `remote_only` not this process's own puts."""
        self.bus.subscribe(key_expr, self._intake(key_expr, expected, handler, max_bytes, cap),
                           remote_only=remote_only)

    def subscribe_raw(self, key_expr: str, handler: Callable[[str, bytes], None]) -> None:
        """handler(key, payload) on the main loop, undecoded (the recorder: it keeps every
        payload, so nothing is rejected before the handler)."""
        self.bus.subscribe(key_expr, self._intake(key_expr, RAW, handler, None, INBOX_CAP))

    def _intake(self, key_expr: str, expected: Any, handler: Callable[[str, Any], None],
                max_bytes: int | None, cap: int) -> Callable[[str, bytes], None]:
        """The Zenoh callback of one subscription: count, reject what cannot be a message
        (max_bytes None: nothing), drop beyond `cap` messages or cap x MESSAGE_BYTES queued,
        hand over the rest."""
        intake = _Intake(key_class(key_expr))
        cls, c, lock = intake.cls, self.counters, self.counters.intake_lock
        cap_bytes = cap * MESSAGE_BYTES
        put, now = self.inbox.put, time.monotonic
        prefix = kind_prefix(expected) if max_bytes is not None and expected is not None \
            else b""

        def _cb(key: str, payload: bytes) -> None:
            with lock:
                if not self.intake_open:
                    return
                c.arrived[cls] += 1
                if max_bytes is not None and not looks_like(payload, prefix, max_bytes):
                    c.early_malformed[cls] += 1
                elif intake.queued >= cap or intake.queued_bytes + len(payload) > cap_bytes:
                    c.inbox_dropped[cls] += 1
                    return
                else:  # queued under the lock: once the intake is closed nothing comes in
                    intake.queued += 1
                    intake.queued_bytes += len(payload)
                    put((handler, expected, key, payload, now(), intake))
                    return
            c.malformed_message(key, DecodeError(
                f"{len(payload)} bytes, not a msgpack map of at most {max_bytes} bytes "
                f"beginning with its kind tag {prefix!r}"),
                count=False)

        return _cb

    def watch_alive(self, key_expr: str, handler: Callable[[str, bool], None]) -> None:
        """handler(key, alive) on the main loop for liveliness tokens under key_expr."""
        put, now = self.inbox.put, time.monotonic
        self.bus.watch_alive(key_expr, lambda key, up: put((handler, ALIVE, key, up, now(),
                                                            None)))

    def call_later(self, delay_s: float, fn: Callable[[], None]) -> None:
        """Run fn on the main loop after delay_s wall seconds."""
        heapq.heappush(self._timers, (time.monotonic() + delay_s, next(self._timer_seq), fn))

    def run_until(self, done: Callable[[], bool], timeout: float | None = None) -> bool:
        """The main loop: dispatch inbox items (and due timers) on this thread until done()
        is true (returns True), the stop flag is set (False) or `timeout` wall seconds pass
        (returns done()). The caller counts a wait that timed out (`wait_timeouts`)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        inbox = self.inbox
        while not done():
            if self.stop.is_set():
                return False
            now = time.monotonic()
            wait = 1.0 if deadline is None else deadline - now
            if self._timers:
                wait = min(wait, self._timers[0][0] - now)
            if deadline is not None and deadline - now <= 0:
                return done()
            try:
                item = take(inbox, wait)
            except queue.Empty:
                item = None
            if item is not None:
                self._dispatch(item)
            while self._timers and self._timers[0][0] <= time.monotonic():
                heapq.heappop(self._timers)[2]()
        return True

    def run(self) -> None:
        """Dispatch until the stop flag is set."""
        self.run_until(lambda: False)

    def drain(self, quiet_s: float = 0.0, cap_s: float = math.inf,
              done: Callable[[], bool] | None = None) -> int:
        """Dispatch what is queued and what still arrives, until nothing came for quiet_s
        (at most cap_s in all); quiet_s = 0: only what is queued. Once done() is true only
        what is queued at that moment is dispatched (a flood never goes quiet). Returns the
        count."""
        deadline = time.monotonic() + cap_s
        count = 0
        last: int | None = None  # items left to take once done
        while (left := deadline - time.monotonic()) > 0 and last != 0:
            if last is None and done is not None and done():
                last = self.inbox.qsize()
                continue
            try:
                item = take(self.inbox, min(quiet_s, left)) if last is None \
                    else self.inbox.get_nowait()
            except queue.Empty:
                break
            if last is not None:
                last -= 1
            if item is not None:
                self._dispatch(item)
                count += 1
        return count

    def _dispatch(self, item: tuple[Any, Any, str, Any, float, _Intake | None]) -> None:
        handler, expected, key, payload, self.received_at, intake = item
        c = self.counters
        if intake is not None:
            with c.intake_lock:
                intake.queued -= 1
                intake.queued_bytes -= len(payload)
        self.payload = payload  # the bytes of the message being handled (the world forwards)
        if expected is ALIVE or expected is RAW:
            if intake is not None:
                c.delivered[intake.cls] += 1
            handler(key, payload)
            return
        msg = self.receive(key, payload, expected)
        if msg is None:
            c.undecodable[intake.cls] += 1
            return
        c.delivered[intake.cls] += 1
        handler(key, msg)

    def announce(self, publishes: tuple[str, ...] = ()) -> None:
        """Declare this process alive (after its subscriptions exist), with the publishers of
        the keys it will put on (and its events) declared first. The set-up is done here, and
        what it built (modules, scenario, controller, Zenoh objects) lives as long as the
        process: `gc.freeze()` takes it out of every later garbage collection, whose full
        passes would otherwise walk it on the main loop (36-69 ms of CPU for a road or
        cmpf_auv agent, 0.0 ms once frozen; docs/performance.md "Soak")."""
        for key in (*publishes, self.keys.events):
            self.bus.declare(key)
        gc.collect()
        gc.freeze()
        self.bus.token(self.keys.alive(self.role, self.ident))

    def enter_realtime(self) -> None:
        """At the start of the main loop: the world and the agents go under SCHED_FIFO in
        `--mode realtime` (shoal/runtime/sched.py); a refusal is logged and reported."""
        self.fifo_priority, note = apply_realtime_scheduling(self.role, self.scenario)
        if note:
            print(f"{self.name}: warning: {note}", file=sys.stderr, flush=True)

    def close_intake(self) -> None:
        """Stop taking messages (callbacks return at once, as if unsubscribed) and count what
        is still queued as `left_at_stop`: from now on the counters are final."""
        with self.counters.intake_lock:
            self.intake_open = False
        while True:
            try:
                item = self.inbox.get_nowait()
            except queue.Empty:
                return
            if item is not None and item[5] is not None:
                self.counters.left_at_stop[item[5].cls] += 1

    def write_outputs(self, series: dict[str, np.ndarray] | None = None,
                      extra: dict[str, Any] | None = None) -> None:
        self.close_intake()
        if self.run_dir is None:
            return
        (self.run_dir / "stats").mkdir(parents=True, exist_ok=True)
        stats = {"role": self.role, "id": self.ident, "incarnation": self.incarnation,
                 "cpu_s": time.process_time(), "max_rss_mb": max_rss_mb(),
                 "wait_timeouts": dict(self.wait_timeouts), "fifo_priority": self.fifo_priority,
                 **self.counters.as_dict(), **(extra or {})}
        (self.run_dir / "stats" / f"{self.out_name}.json").write_text(
            json.dumps(stats, indent=1, default=json_default))
        if series is not None:
            (self.run_dir / "series").mkdir(parents=True, exist_ok=True)
            np.savez(self.run_dir / "series" / f"{self.out_name}.npz", **series)
            shutil.rmtree(self.run_dir / "series" / f".{self.out_name}.chunks",
                          ignore_errors=True)

    def series_log(self) -> SeriesLog:
        """This process's per-tick series; with a RUN_DIR its full chunks go to
        `series/.<name>.chunks/` until `write_outputs` joins them (a SIGKILLed process
        leaves them there). Each ident seals at its own tick (`SEAL_STRIDE`)."""
        spill = None if self.run_dir is None \
            else self.run_dir / "series" / f".{self.out_name}.chunks"
        return SeriesLog(spill, phase=self.ident * SEAL_STRIDE)

    def close(self) -> None:
        self.bus.close()


def max_rss_mb() -> float | None:
    """Peak resident memory of this process image (VmHWM, MB). Not getrusage's ru_maxrss: on
    Linux it carries the launcher's RSS over fork + exec into every child."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return round(int(line.split()[1]) / 1024.0, 1)
    except OSError:
        pass
    return None


def json_default(x: Any) -> Any:
    """numpy scalars and arrays in stats become plain JSON numbers and lists."""
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"{type(x).__name__} is not JSON serializable")
