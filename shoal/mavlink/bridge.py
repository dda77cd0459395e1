"""The bridge process logic: fleet messages in (Zenoh), MAVLink out (one socket per system).

The bridge subscribes to the world's TickRecord (each tick's Clock with every vehicle's state
and the target reports, and the Commands the world received, with their diagnostics and
PathInfo), the fleet control key and the agents' liveliness: one message per tick, not every
vehicle's keys (docs/protocol.md). Subscription callbacks only hand over to the inbox; a
wall-time loop folds the inbox into per-system `Track`s, sends HEARTBEAT and HOME_POSITION at
1 Hz and telemetry at `rate` Hz per system, and polls every socket for what the ground station
sends back (never blocking): commands (pause/resume), parameter, mission and FTP requests, each
answered from the addressed system's socket. The bridge only reads fleet traffic and publishes
FleetControl on a ground-station command, so a dead or slow bridge never holds the fleet.

With `targets_as_traffic` the targets are not MAVLink systems: the first vehicle's socket sends
each target as AIS_VESSEL at 1 Hz (a vehicle's traffic receiver, as a ground station shows it).
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

from pymavlink import mavutil

from proto import Clock, DecodeError, Event, FleetControl, Keys, TickRecord, decode, encode
from proto.keys import vehicle_id_of
from shoal import __version__
from shoal.mavlink.commands import command_ack, command_result, requested_message
from shoal.mavlink.ftp import ftp_reply
from shoal.mavlink.geo import Origin
from shoal.mavlink.mission import answer_mission, waypoints
from shoal.mavlink.params import answer_param, parameters
from shoal.mavlink.systems import COMPONENT, System
from shoal.mavlink.telemetry import (
    Track,
    ais_vessel,
    autopilot_version,
    heartbeat,
    home_position,
    system_status,
    telemetry,
    update,
)
from shoal.runtime.transport import Bus

log = logging.getLogger(__name__)
mav = mavutil.mavlink

HEARTBEAT_S = 1.0
POLL_S = 0.02  # wall s between polls of the ground-station sockets
MAX_READ = 64  # messages read per socket per poll
DUPLICATE_S = 1.0  # a ground station on a UDP server link sends each message to every socket
# the newest TickRecords folded when the bridge fell behind (a track keeps only the latest
# sample; 2 s of sim time at the default 10 Hz control rate)
MAX_BEHIND = 20
PARAM_KINDS = ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET")
MISSION_KINDS = ("MISSION_REQUEST_LIST", "MISSION_REQUEST_INT", "MISSION_REQUEST",
                 "MISSION_COUNT", "MISSION_CLEAR_ALL")


class MavlinkBridge:
    """Bridges one run to a MAVLink endpoint (`out_url`, a pymavlink connection string)."""

    def __init__(self, bus: Bus, run: str, systems: list[System], out_url: str,
                 origin: Origin, rate: float = 5.0,
                 clock: Callable[[], float] = time.monotonic,
                 scenario: dict[str, Any] | None = None,
                 targets_as_traffic: bool = False) -> None:
        if not rate > 0:
            raise ValueError("rate must be positive")
        scenario = scenario if scenario is not None else {}
        self.bus, self.keys = bus, Keys(run)
        self.origin, self.period, self.clock = origin, 1.0 / rate, clock
        self.tracks: dict[int, Track] = {s.sysid: Track() for s in systems}
        self.errors: dict[int, int] = {s.sysid: 0 for s in systems}
        self._vehicle = {s.ident: s.sysid for s in systems if s.kind == "vehicle"}
        self._target = {s.ident: s.sysid for s in systems if s.kind == "target"}
        vehicles = [s for s in systems if s.kind == "vehicle"]
        # the MAVLink systems; with targets_as_traffic the targets go out as AIS_VESSEL
        self.traffic = [s for s in systems if s.kind == "target"] \
            if targets_as_traffic and vehicles else []
        self.systems = [s for s in systems if s not in self.traffic]
        self._ours = {s.sysid for s in self.systems}
        self.params = {s.sysid: parameters(s, scenario) for s in self.systems}
        self.missions = {s.sysid: waypoints(s, scenario, origin) for s in self.systems}
        self.skipped = 0  # TickRecords left out when the bridge fell behind
        self.paused = False
        self.stopped = threading.Event()
        self.commands_handled = 0
        self._recent: dict[tuple, float] = {}  # command identity -> wall time first seen
        self._inbox: queue.SimpleQueue = queue.SimpleQueue()  # from the Zenoh callbacks
        self.conns: dict[int, Any] = {
            s.sysid: mavutil.mavlink_connection(out_url, source_system=s.sysid,
                                                source_component=COMPONENT)
            for s in self.systems}

    # -- fleet side: the Zenoh callbacks hand over, `drain` folds on the main loop --------
    def start(self) -> None:
        def handing_over(handler: Callable[[str, Any], None]) -> Callable[[str, Any], None]:
            return lambda key, value: self._inbox.put((handler, key, value))

        self.bus.subscribe(self.keys.record, handing_over(self._on_record))
        self.bus.subscribe(self.keys.control, handing_over(self._on_control))
        self.bus.watch_alive(self.keys.alive("agent", "*"), handing_over(self._on_alive))
        self.bus.token(self.keys.alive("bridge", "mavlink"))

    def drain(self) -> None:
        """Fold everything the fleet sent since the last call into the tracks; of the
        TickRecords only the newest MAX_BEHIND (the others are counted in `skipped`)."""
        items = []
        while True:
            try:
                items.append(self._inbox.get_nowait())
            except queue.Empty:
                break
        records = [i for i, (handler, _, _) in enumerate(items) if handler == self._on_record]
        skip = set(records[:-MAX_BEHIND])
        self.skipped += len(skip)
        for i, (handler, key, value) in enumerate(items):
            if i not in skip:
                handler(key, value)

    def _fold(self, sysid: int | None, payload: bytes) -> None:
        if sysid is None:
            return
        try:
            msg = decode(payload)
        except DecodeError:
            self.errors[sysid] += 1
            return
        update(self.tracks[sysid], msg, self.clock())

    def _on_vehicle(self, key: str, payload: bytes) -> None:
        self._fold(self._vehicle.get(vehicle_id_of(key) or -1), payload)

    def _on_record(self, key: str, payload: bytes) -> None:
        """The world's tick: its Clock and the Commands it received."""
        try:
            record = decode(payload, TickRecord)
        except DecodeError:
            return
        for item_key, item in zip(record.keys, record.payloads, strict=False):
            if item_key == self.keys.clock:
                self._on_clock(item_key, item)
            elif item_key.endswith("/cmd"):
                self._on_vehicle(item_key, item)

    def _on_clock(self, key: str, payload: bytes) -> None:
        """Every vehicle's state and the target reports; a paused Clock pauses."""
        try:
            msg = decode(payload, Clock)
        except DecodeError:
            return
        self.paused = msg.paused
        now = self.clock()
        for state in msg.states:
            sysid = self._vehicle.get(state.id)
            if sysid is not None:
                update(self.tracks[sysid], state, now)
        for target in msg.targets:
            sysid = self._target.get(target.id)
            if sysid is not None:
                update(self.tracks[sysid], target, now)

    def _on_control(self, key: str, payload: bytes) -> None:
        try:
            msg = decode(payload, FleetControl)
        except DecodeError:
            return
        if msg.action in ("pause", "resume"):
            self.paused = msg.action == "pause"
        elif msg.action == "stop":
            self.stopped.set()

    def _on_alive(self, key: str, alive: bool) -> None:
        try:
            sysid = self._vehicle.get(int(key.rsplit("/", 1)[1]))
        except ValueError:
            return
        if sysid is not None:
            self.tracks[sysid].agent_alive = alive

    # -- MAVLink side -------------------------------------------------------------------
    def send_heartbeats(self) -> None:
        self.drain()
        now = self.clock()
        beats = [(s.sysid, heartbeat(s, system_status(s, self.tracks[s.sysid], now,
                                                      self.paused)))
                 for s in self.systems]
        homes = [(s.sysid, home_position(s, self.origin)) for s in self.systems]
        for sysid, msg in beats + [(sysid, m) for sysid, m in homes if m is not None]:
            self._send(sysid, msg)
        if self.traffic:
            sender = next(s.sysid for s in self.systems if s.kind == "vehicle")
            for target in self.traffic:
                ais = ais_vessel(target, self.tracks[target.sysid], self.origin, now)
                if ais is not None:
                    self._send(sender, ais)

    def send_telemetry(self) -> None:
        self.drain()
        batches = [(s.sysid, telemetry(s, self.tracks[s.sysid], self.origin,
                                       self.errors[s.sysid])) for s in self.systems]
        for sysid, msgs in batches:
            for msg in msgs:
                self._send(sysid, msg)

    def _send(self, sysid: int, msg: Any) -> None:
        try:
            self.conns[sysid].mav.send(msg)
        except OSError as exc:  # nobody listening yet (ICMP refusals) or network down
            log.debug("send from system %d: %s", sysid, exc)

    def poll(self) -> int:
        """Read whatever the ground station sent to any socket; returns messages read."""
        count = 0
        for conn in self.conns.values():
            for _ in range(MAX_READ):
                try:
                    msg = conn.recv_msg()
                except OSError:
                    break
                if msg is None:
                    break
                count += 1
                self._handle(msg)
        return count

    def _handle(self, msg: Any) -> None:
        if msg.get_srcSystem() in self._ours:
            return  # our own traffic, echoed by a router
        kind = msg.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            handle = self._command
        elif kind in PARAM_KINDS:
            handle = self._answer(lambda sysid, m: answer_param(self.params[sysid], m))
        elif kind in MISSION_KINDS:
            handle = self._answer(lambda sysid, m: answer_mission(self.missions[sysid],
                                                                  self.origin.alt, m))
        elif kind == "FILE_TRANSFER_PROTOCOL":
            handle = self._answer(lambda sysid, m: [r] if (r := ftp_reply(m)) else [])
        else:
            return  # heartbeats, acknowledgements...: tolerated, ignored
        target = msg.target_system
        if target != 0 and target not in self._ours:
            return  # for another vehicle on the same link
        if self._duplicate(msg):
            return
        handle(msg)

    def _answer(self, replies: Callable[[int, Any], list[Any]]) -> Callable[[Any], None]:
        """A handler that answers from the addressed system (every system on a broadcast)."""
        def handle(msg: Any) -> None:
            targets = [msg.target_system] if msg.target_system != 0 else sorted(self._ours)
            for sysid in targets:
                for reply in replies(sysid, msg):
                    self._send(sysid, reply)
        return handle

    def _command(self, msg: Any) -> None:
        target = msg.target_system
        result, action = command_result(msg.command, msg.param1)
        if action is not None:
            self.paused = action == "pause"
            self.bus.publish(self.keys.control,
                             encode(FleetControl(action=action, source="mavlink")))
            t = max(tr.t for tr in self.tracks.values()) if self.tracks else 0.0
            self.bus.publish(self.keys.events, encode(Event(
                t=t, level="info", source="bridge",
                text=f"{action} requested by MAVLink system {msg.get_srcSystem()}")))
        self.commands_handled += 1
        sysid = target if target != 0 else self.systems[0].sysid
        self._send(sysid, command_ack(msg.command, result, msg.get_srcSystem(),
                                      msg.get_srcComponent()))
        wanted = requested_message(msg.command, msg.param1)
        system = next(s for s in self.systems if s.sysid == sysid)
        if wanted == mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self._send(sysid, autopilot_version(__version__))
        elif wanted == mav.MAVLINK_MSG_ID_HOME_POSITION:
            home = home_position(system, self.origin)
            if home is not None:
                self._send(sysid, home)

    def _duplicate(self, msg: Any) -> bool:
        """The same command (sender, sequence number, content) seen on another socket."""
        now = self.clock()
        self._recent = {k: t for k, t in self._recent.items() if now - t < DUPLICATE_S}
        ident = (msg.get_srcSystem(), msg.get_srcComponent(), msg.get_seq(),
                 bytes(msg.get_msgbuf()[10:]))
        if ident in self._recent:
            return True
        self._recent[ident] = now
        return False

    def run(self, stop: threading.Event) -> None:
        """Loop on wall time until `stop` or a fleet 'stop' is seen."""
        next_beat = next_telemetry = self.clock()
        while not stop.is_set() and not self.stopped.is_set():
            self.drain()
            now = self.clock()
            if now >= next_beat:
                self.send_heartbeats()
                next_beat = max(next_beat + HEARTBEAT_S, now)
            if now >= next_telemetry:
                self.send_telemetry()
                next_telemetry = max(next_telemetry + self.period, now)
            self.poll()
            wait = min(next_beat, next_telemetry, self.clock() + POLL_S) - self.clock()
            if wait > 0:
                stop.wait(wait)

    def close(self) -> None:
        for conn in self.conns.values():
            try:
                conn.close()
            except OSError:
                pass
