"""The live Foxglove bridge: a running fleet over the Foxglove WebSocket protocol (foxglove-sdk).

A read-only fleet subscriber, like the recorder: the world's TickRecord (each tick's Clock, with
every vehicle's state, and the Commands with their Diagnostics and PathInfo), events,
priorities and control; never a vehicle's own keys. It serves the json channels of the
recording (channels.FoxgloveConverter: /tf, poses, fixes, scenes, diagnostics, events,
priorities) with log times in sim time, and broadcasts the sim time as the server time, so the
app's clock follows the fleet.

The app may pause and resume the fleet: services `pause` and `resume`, and the boolean
parameter `paused`; each becomes a FleetControl on the control key (the world obeys it). The
parameter's value is what the world's Clock says (`paused`), published to the app on change.

Threads (docs/protocol.md, "Process threads"): the Zenoh callbacks and the SDK's callbacks
(subscribe, services, parameters) only hand over to the inbox; one main loop decodes, converts,
logs and publishes. Logging never blocks: the SDK queues per client and drops the oldest data
message of a slow client (`message_backlog_size`), so a dead or slow viewer never holds the
fleet.
"""

from __future__ import annotations

import json
import queue
import threading
from collections.abc import Callable, Iterator
from typing import Any

import foxglove
from foxglove import Capability, Channel, Context, Parameter, Schema, Service, ServiceSchema
from foxglove.websocket import ServerListener

from proto import (
    Clock,
    Command,
    DecodeError,
    Event,
    FleetControl,
    Keys,
    Message,
    TickRecord,
    decode,
    encode,
)
from shoal.foxglove.channels import SCHEMAS, FoxgloveConverter, encode_json, topics_of
from shoal.mavlink.geo import Origin
from shoal.runtime.inbox import take
from shoal.runtime.transport import Bus

PAUSED = "paused"  # the parameter
POLL_S = 0.2  # wall s the main loop waits for the inbox before checking `stop`
# ticks a bridge that cannot keep up still shows, newest first: with the world's 10 Hz default
# control rate, 2 s of sim time; what is older than that is history (the recording has it)
MAX_BEHIND = 20
TOKEN = ("bridge", "foxglove")  # liveliness token alive/bridge/foxglove


class BridgeListener(ServerListener):
    """The SDK's callbacks: each hands over to the bridge's inbox and returns."""

    def __init__(self, bridge: LiveFoxglove) -> None:
        self.bridge = bridge

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self.bridge.inbox.put(("subscribed", channel.topic, None))

    def on_get_parameters(self, client: Any, param_names: list[str],
                          request_id: str | None = None) -> list[Parameter]:
        if param_names and PAUSED not in param_names:
            return []
        return [Parameter(PAUSED, value=self.bridge.paused)]

    def on_set_parameters(self, client: Any, parameters: list[Parameter],
                          request_id: str | None = None) -> list[Parameter]:
        for p in parameters:
            if p.name == PAUSED and isinstance(p.get_value(), bool):
                self.bridge.inbox.put(("control", "pause" if p.get_value() else "resume",
                                       None))
                return [Parameter(PAUSED, value=bool(p.get_value()))]
        return [Parameter(PAUSED, value=self.bridge.paused)]


class LiveFoxglove:
    """Serves run `run` to Foxglove on host:port (port 0: any free port, see `port`)."""

    def __init__(self, bus: Bus, run: str, scenario: dict[str, Any],
                 origin: Origin | None = None, port: int = 0,
                 host: str = "127.0.0.1") -> None:
        self.bus, self.keys = bus, Keys(run)
        self.converter = FoxgloveConverter(scenario, origin)
        self.converter.map_scene(0.0)  # paths and lanes (scipy) before the run
        self.context = Context()
        self.inbox: queue.SimpleQueue = queue.SimpleQueue()
        self.channels: dict[str, Channel] = {}
        self.subscribed: set[str] = set()  # topics some viewer subscribed to
        self.sim_ns = 0
        self.paused = False
        self.stopped = threading.Event()  # a FleetControl 'stop' was seen
        self.counts = {"ticks": 0, "logged": 0, "malformed": 0, "controls": 0, "skipped": 0}
        self.server = foxglove.start_server(
            name=f"shoal {run}", host=host, port=port, context=self.context,
            capabilities=[Capability.Time, Capability.Parameters, Capability.Services],
            supported_encodings=["json"], server_listener=BridgeListener(self),
            services=[self._service("pause"), self._service("resume")])
        # every channel the run can have, advertised before any viewer connects (a channel
        # added later is advertised then: a viewer that subscribes at once was seen to be
        # told the channel is unknown)
        for topic, schema in topics_of(scenario):
            self._channel(topic, schema)

    @property
    def port(self) -> int:
        return self.server.port

    def _service(self, action: str) -> Service:
        def handler(request: Any) -> bytes:
            self.inbox.put(("control", action, None))
            return json.dumps({"success": True, "message": f"{action} requested"}).encode()

        return Service(action, schema=ServiceSchema("std_srvs/Trigger"), handler=handler)

    # -- fleet side ---------------------------------------------------------------------
    def start(self) -> None:
        """Subscribe (callbacks hand over), then announce alive/bridge/foxglove."""
        put = self.inbox.put

        def handing_over(kind: str) -> Callable[[str, bytes], None]:
            return lambda key, payload: put((kind, key, payload))

        self.bus.subscribe(self.keys.record, handing_over("record"))
        for key in (self.keys.events, self.keys.priorities, self.keys.control):
            self.bus.subscribe(key, handing_over("sample"))
        self.bus.token(self.keys.alive(*TOKEN))

    def drain(self, timeout: float = 0.0) -> int:
        """Handle what was handed over, waiting at most `timeout` s for the first item;
        returns the items handled. A bridge that fell behind shows the newest MAX_BEHIND
        ticks and skips (counts) the older ones: a viewer wants the fleet as it is now."""
        try:
            first = take(self.inbox, timeout)
        except queue.Empty:
            return 0
        items = [first]
        while True:
            try:
                items.append(self.inbox.get_nowait())
            except queue.Empty:
                break
        records = [i for i, item in enumerate(items) if item[0] == "record"]
        skip = set(records[:-MAX_BEHIND]) if len(records) > MAX_BEHIND else set()
        self.counts["skipped"] += len(skip)
        for i, item in enumerate(items):
            if i not in skip:
                self._handle(*item)
        return len(items) - len(skip)

    def _handle(self, kind: str, key: str, payload: Any) -> None:
        if kind == "record":
            try:
                record = decode(payload, TickRecord)
            except DecodeError:
                self.counts["malformed"] += 1
                return
            for item_key, msg in self._record_items(record):
                if isinstance(msg, Clock):
                    self._set_paused(msg.paused)
                self._show(item_key, msg)
            self.counts["ticks"] += 1
            self.server.broadcast_time(self.sim_ns)
        elif kind == "sample":
            try:
                msg = decode(payload)
            except DecodeError:
                self.counts["malformed"] += 1
                return
            if isinstance(msg, FleetControl):
                self._on_control(msg)
            self._show(key, msg)
        elif kind == "control":
            self._request(key)
        elif kind == "subscribed":
            self.subscribed.add(key)
            if key != "/scene/map":
                return
            # a viewer that joined late: the map now, not at the next MAP_PERIOD_S
            self._log("/scene/map", "foxglove.SceneUpdate",
                      self.converter.map_scene(self.sim_ns * 1e-9), self.sim_ns)

    def _record_items(self, record: TickRecord) -> Iterator[tuple[str, Message]]:
        """A TickRecord's items, decoded, with each Command's PathInfo on its path key."""
        for item_key, item in zip(record.keys, record.payloads, strict=False):
            try:
                msg = decode(item)
            except DecodeError:
                self.counts["malformed"] += 1
                continue
            yield item_key, msg
            if isinstance(msg, Command) and msg.path is not None:
                yield self.keys.path(msg.id), msg.path

    def _show(self, key: str, msg: Message) -> None:
        t = getattr(msg, "t", None)
        if t is not None:
            t_ns = int(round(t * 1e9))
            if key == self.keys.clock:
                self.sim_ns = max(self.sim_ns, t_ns)
        else:
            t_ns = self.sim_ns
        for topic, schema, body in self.converter.convert(key, msg, t_ns * 1e-9):
            self._log(topic, schema, body, t_ns)

    def _channel(self, topic: str, schema: str) -> Channel:
        ch = self.channels.get(topic)
        if ch is None:
            ch = self.channels[topic] = Channel(
                topic, message_encoding="json", context=self.context,
                schema=Schema(name=schema, encoding="jsonschema",
                              data=json.dumps(SCHEMAS[schema]).encode()))
        return ch

    def _log(self, topic: str, schema: str, body: dict[str, Any], t_ns: int) -> None:
        self._channel(topic, schema).log(encode_json(body), log_time=t_ns)
        self.counts["logged"] += 1

    def _set_paused(self, paused: bool) -> None:
        """The world's Clock says whether the fleet is paused: the `paused` parameter."""
        if paused != self.paused:
            self.paused = paused
            self.server.publish_parameter_values([Parameter(PAUSED, value=paused)])

    def _on_control(self, msg: FleetControl) -> None:
        if msg.action == "stop":
            self.stopped.set()

    def _request(self, action: str) -> None:
        """Pause or resume asked by the app: a FleetControl and an Event, from the main loop."""
        self.counts["controls"] += 1
        self.bus.publish(self.keys.control, encode(FleetControl(action=action,
                                                                    source="foxglove")))
        self.bus.publish(self.keys.events, encode(Event(
            t=self.sim_ns * 1e-9, level="info", source="bridge",
            text=f"{action} requested from Foxglove")))

    def run(self, stop: threading.Event) -> None:
        """Until `stop` or a fleet 'stop'."""
        while not stop.is_set() and not self.stopped.is_set():
            self.drain(POLL_S)

    def close(self) -> None:
        self.server.stop()
        for ch in self.channels.values():
            ch.close()
