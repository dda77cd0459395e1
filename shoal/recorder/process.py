"""The recorder process: writes RUN_DIR/run.mcap of everything the fleet says.

It subscribes to the world's TickRecord (each tick's Clock and every Command, with the
PathInfo a Command carries) and to the keys that are not in it (priorities, control, events);
each recorded item goes on the channel of its original key, so the file is the same as if every
key had been subscribed to, at one message per tick instead of one per vehicle
(docs/performance.md).

The file stands alone: metadata "shoal" (run id, scenario, seed, mode, Shoal version, wall
start, geodetic origin) and the resolved scenario as the attachment scenario.toml.

Channels: every key (topic = the Zenoh key, message encoding "msgpack", no schema;
undecodable payloads are kept too), plus json channels with Foxglove schemas from
foxglove.channels.FoxgloveConverter. log_time is sim time (ns): the message's own `t`, else the
latest clock. On stop it drains what is still arriving, then closes the file with finish().
"""

from __future__ import annotations

import datetime as dt
import time
from pathlib import Path
from typing import Any

import tomli_w
from mcap.writer import CompressionType, Writer

import shoal
from proto import Clock, Command, DecodeError, TickRecord, decode, encode, key_class
from shoal.foxglove.channels import FoxgloveConverter, JsonChannels
from shoal.mavlink.geo import origin_of, origin_text
from shoal.runtime.node import Node

QUIET_S = 0.3  # on stop: finish once nothing arrived for this long
DRAIN_CAP_S = 10.0


def run_metadata(run_id: str, scenario: dict[str, Any], wall_ns: int) -> dict[str, str]:
    """The MCAP metadata record "shoal" (strings only)."""
    start = dt.datetime.fromtimestamp(wall_ns / 1e9, dt.UTC).isoformat(timespec="milliseconds")
    return {"run_id": run_id, "scenario": str(scenario["name"]),
            "seed": str(scenario["run"]["seed"]), "mode": str(scenario["run"]["mode"]),
            "duration_s": repr(float(scenario["run"]["duration"])),
            "shoal_version": shoal.__version__, "wall_start": start,
            "origin": origin_text(origin_of(scenario))}


def write_header(writer: Writer, run_id: str, scenario: dict[str, Any], wall_ns: int) -> None:
    """What makes the file stand alone: the metadata record and the resolved scenario."""
    writer.add_metadata("shoal", run_metadata(run_id, scenario, wall_ns))
    writer.add_attachment(create_time=wall_ns, log_time=0, name="scenario.toml",
                          media_type="application/toml", data=tomli_w.dumps(scenario).encode())


class Recorder:
    def __init__(self, node: Node, path: Path) -> None:
        self.node = node
        self.fh = open(path, "wb")
        self.writer = Writer(self.fh, compression=CompressionType.ZSTD, chunk_size=256 * 1024)
        self.writer.start(profile="", library=f"shoal {shoal.__version__}")
        write_header(self.writer, node.keys.run, node.scenario, time.time_ns())
        self.json = JsonChannels(self.writer)
        self.foxglove = FoxgloveConverter(node.scenario) if node.scenario["recorder"]["foxglove"] \
            else None
        if self.foxglove is not None:  # build the map (paths, lanes: scipy) before the run
            self.foxglove.map_scene(0.0)
        self.raw: dict[str, int] = {}
        self.closed = False
        self.sim_ns = 0
        self.count = 0
        self.final_seen = False  # the world's final Clock is recorded: the run is over

    def on_sample(self, key: str, payload: bytes) -> None:
        if not self.closed:
            self.write(key, payload, time.time_ns())

    def on_record(self, key: str, payload: bytes) -> None:
        """A TickRecord: each of its items on its own key; a Command's PathInfo on the path
        key of its vehicle (the bytes the agent put there: same encoder)."""
        if self.closed:
            return
        try:
            record = decode(payload, TickRecord)
        except DecodeError as err:
            self.node.counters.malformed_message(key, err)
            self.write(key, payload, time.time_ns())  # kept, as any undecodable payload
            return
        wall_ns = time.time_ns()
        for item_key, item in zip(record.keys, record.payloads, strict=False):
            msg = self.write(item_key, item, wall_ns)
            if isinstance(msg, Command) and msg.path is not None:
                self.write(self.node.keys.path(msg.id), encode(msg.path), wall_ns)

    def write(self, key: str, payload: bytes, wall_ns: int) -> object:
        """Record one message on its key's channel (and its Foxglove channels); returns it
        decoded, or None."""
        counters = self.node.counters
        counters.received[key_class(key)] += 1
        msg = None
        try:
            msg = decode(payload)
        except DecodeError as err:
            counters.malformed_message(key, err)
        if msg is not None and hasattr(msg, "t"):
            t_ns = int(round(msg.t * 1e9))
            if isinstance(msg, Clock):
                self.sim_ns = max(self.sim_ns, t_ns)
                self.final_seen |= msg.final
        else:
            t_ns = self.sim_ns
        cid = self.raw.get(key)
        if cid is None:
            cid = self.raw[key] = self.writer.register_channel(
                topic=key, message_encoding="msgpack", schema_id=0)
        self.writer.add_message(channel_id=cid, log_time=t_ns, publish_time=wall_ns,
                                data=payload)
        self.count += 1
        if msg is not None and self.foxglove is not None:
            for topic, schema, body in self.foxglove.convert(key, msg, t_ns * 1e-9):
                self.json.write(topic, schema, body, t_ns, wall_ns)
        return msg

    def close(self) -> None:
        self.closed = True
        self.writer.finish()
        self.fh.close()


def subscribe(node: Node, rec: Recorder) -> None:
    """The TickRecord and every key it does not carry (docs/protocol.md)."""
    keys = node.keys
    node.subscribe_raw(keys.record, rec.on_record)
    for key in (keys.priorities, keys.control, keys.events):
        node.subscribe_raw(key, rec.on_sample)


def main(node: Node) -> int:
    if node.run_dir is None:
        raise SystemExit("recorder: --run-dir is required")
    node.run_dir.mkdir(parents=True, exist_ok=True)
    # a restarted recorder writes a new segment; the launcher merges them (shoal recover)
    name = f"run.{node.incarnation}.mcap" if node.incarnation else "run.mcap"
    rec = Recorder(node, node.run_dir / name)
    subscribe(node, rec)
    node.announce()
    node.run()
    # the backlog, then what still arrives; after the world's final Clock only the backlog
    # (under a flood nothing goes quiet: the drain would last DRAIN_CAP_S)
    node.drain(QUIET_S, DRAIN_CAP_S, done=lambda: rec.final_seen)
    if not node.inbox.empty():  # the cap came first: what is still queued is not recorded
        node.wait_timeouts["drain"] += 1
    rec.close()
    node.write_outputs(None, {"recorded": rec.count})
    return 0
