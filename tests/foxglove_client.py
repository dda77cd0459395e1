"""A Foxglove WebSocket client for tests: the `websockets` package speaking the protocol of
foxglove-sdk's server (subprotocol foxglove.sdk.v1; JSON control messages, binary frames:
0x01 message data [u32 subscription, u64 log time ns, payload], 0x02 server time [u64 ns],
0x03 service response [u32 service, u32 call, u32 len, encoding, payload]). It subscribes to
every channel the server advertises, as the Foxglove app does, and keeps what arrives."""

from __future__ import annotations

import json
import socket
import struct
import threading
import time
from collections import defaultdict
from collections.abc import Callable
from typing import Any

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

SUBPROTOCOL = "foxglove.sdk.v1"


def open_socket(port: int, timeout: float, **kwargs: Any) -> ClientConnection:
    """Connect, retrying while the server is not listening yet (bounded by `timeout`)."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            conn = connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL],
                           open_timeout=5, **kwargs)
            return conn.__enter__()  # closed by its owner (close/kill), not by a with block
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)  # polling a port that is not open yet: nothing to wait on


class FoxgloveClient:
    def __init__(self, port: int, timeout: float = 30.0) -> None:
        self.ws = open_socket(port, timeout)
        self.server_info = json.loads(self.ws.recv(timeout=timeout))
        self.cond = threading.Condition()
        self.topics: dict[int, str] = {}  # channel id -> topic
        self.channels: dict[str, dict[str, Any]] = {}  # topic -> advertised channel
        self.services: dict[str, int] = {}
        self.messages: dict[str, list[tuple[int, dict[str, Any]]]] = defaultdict(list)
        self.times: list[int] = []
        self.parameters: list[dict[str, Any]] = []  # every parameterValues message
        self.responses: dict[int, dict[str, Any]] = {}
        self._subs: dict[int, str] = {}
        self._calls = 0
        self.closed = False
        self.ws.send(json.dumps({"op": "subscribeParameterUpdates",
                                 "parameterNames": ["paused"]}))
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        try:
            for frame in self.ws:
                with self.cond:
                    self._handle(frame)
                    self.cond.notify_all()
        except (ConnectionClosed, OSError):
            pass
        with self.cond:
            self.closed = True
            self.cond.notify_all()

    def _handle(self, frame: str | bytes) -> None:
        if isinstance(frame, str):
            msg = json.loads(frame)
            if msg["op"] == "advertise":
                subs = []
                for ch in msg["channels"]:
                    self.topics[ch["id"]] = ch["topic"]
                    self.channels[ch["topic"]] = ch
                    self._subs[ch["id"]] = ch["topic"]
                    subs.append({"id": ch["id"], "channelId": ch["id"]})
                self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            elif msg["op"] == "advertiseServices":
                self.services.update({s["name"]: s["id"] for s in msg["services"]})
            elif msg["op"] == "parameterValues":
                self.parameters.append(msg)
        elif frame[0] == 0x01:
            sub, log_time = struct.unpack_from("<IQ", frame, 1)
            self.messages[self._subs[sub]].append((log_time, json.loads(frame[13:])))
        elif frame[0] == 0x02:
            self.times.append(struct.unpack_from("<Q", frame, 1)[0])
        elif frame[0] == 0x03:
            _service, call, n = struct.unpack_from("<III", frame, 1)
            self.responses[call] = json.loads(frame[13 + n:])

    def wait(self, predicate: Callable[[], Any], what: str, timeout: float = 30.0) -> Any:
        with self.cond:
            if not self.cond.wait_for(lambda: predicate() or self.closed, timeout) \
                    or not predicate():
                raise AssertionError(f"timed out waiting for {what}"
                                     + (" (connection closed)" if self.closed else ""))
            return predicate()

    def count(self, topic: str) -> int:
        with self.cond:
            return len(self.messages.get(topic, []))

    def call(self, service: str, timeout: float = 30.0) -> dict[str, Any]:
        """Call a service with an empty json request; its json response."""
        self.wait(lambda: service in self.services, f"service {service} advertised", timeout)
        with self.cond:
            self._calls += 1
            call = self._calls
        enc = b"json"
        self.ws.send(b"\x02" + struct.pack("<III", self.services[service], call, len(enc))
                     + enc + b"{}")
        return self.wait(lambda: self.responses.get(call), f"response of {service}", timeout)

    def set_parameter(self, name: str, value: Any) -> None:
        self.ws.send(json.dumps({"op": "setParameters",
                                 "parameters": [{"name": name, "value": value}]}))

    def paused_values(self) -> list[bool]:
        with self.cond:
            return [p["value"] for m in self.parameters for p in m["parameters"]
                    if p["name"] == "paused"]

    def kill(self) -> None:
        """Drop the connection as a killed viewer does: no close handshake."""
        self.ws.socket.shutdown(socket.SHUT_RDWR)
        self.ws.socket.close()

    def close(self) -> None:
        self.ws.close()


class SlowClient:
    """A viewer that subscribes to every channel advertised until `topics` are, then never
    reads again (its socket buffers fill: the server must drop, not wait)."""

    def __init__(self, port: int, topics: set[str], timeout: float = 30.0) -> None:
        self.ws = open_socket(port, timeout, max_queue=1)
        deadline = time.monotonic() + timeout
        seen: set[str] = set()
        while not topics <= seen:
            frame = self.ws.recv(timeout=max(0.1, deadline - time.monotonic()))
            if isinstance(frame, str) and json.loads(frame)["op"] == "advertise":
                chans = json.loads(frame)["channels"]
                seen |= {c["topic"] for c in chans}
                self.ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                    {"id": c["id"], "channelId": c["id"]} for c in chans]}))

    def close(self) -> None:
        self.ws.socket.close()
