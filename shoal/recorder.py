"""The recorder process: subscribes to shoal/<run>/** and writes RUN_DIR/run.mcap.

Channels: every key as received (topic = the Zenoh key, message encoding "msgpack", no schema;
undecodable payloads are kept too), plus json channels with Foxglove schemas from
shoal.foxglove.FoxgloveConverter. log_time is sim time (ns): the message's own `t`, else the
latest clock. On stop it drains what is still arriving, then closes the file with finish().
"""

from __future__ import annotations

import time
from pathlib import Path

from mcap.writer import CompressionType, Writer

from proto import Clock, DecodeError, decode, key_class
from shoal.foxglove import FoxgloveConverter, JsonChannels
from shoal.node import Node

QUIET_S = 0.3  # on stop: finish once nothing arrived for this long
DRAIN_CAP_S = 10.0


class Recorder:
    def __init__(self, node: Node, path: Path) -> None:
        self.node = node
        self.fh = open(path, "wb")
        self.writer = Writer(self.fh, compression=CompressionType.ZSTD, chunk_size=256 * 1024)
        self.writer.start(profile="", library="shoal")
        self.json = JsonChannels(self.writer)
        self.foxglove = FoxgloveConverter(node.scenario) if node.scenario["recorder"]["foxglove"] \
            else None
        if self.foxglove is not None:  # build the map (paths, lanes: scipy) before the run
            self.foxglove.map_scene(0.0)
        self.raw: dict[str, int] = {}
        self.closed = False
        self.sim_ns = 0
        self.count = 0

    def on_sample(self, key: str, payload: bytes) -> None:
        if not self.closed:
            self.write(key, payload, time.time_ns())

    def write(self, key: str, payload: bytes, wall_ns: int) -> None:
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

    def close(self) -> None:
        self.closed = True
        self.writer.finish()
        self.fh.close()


def main(node: Node) -> int:
    if node.run_dir is None:
        raise SystemExit("recorder: --run-dir is required")
    node.run_dir.mkdir(parents=True, exist_ok=True)
    # a restarted recorder writes a new segment; the launcher merges them (shoal recover)
    name = f"run.{node.incarnation}.mcap" if node.incarnation else "run.mcap"
    rec = Recorder(node, node.run_dir / name)
    node.subscribe_raw(node.keys.all, rec.on_sample)
    node.announce()
    node.run()
    node.drain(QUIET_S, DRAIN_CAP_S)  # the backlog, then what still arrives
    rec.close()
    node.write_outputs(None, {"recorded": rec.count})
    return 0
