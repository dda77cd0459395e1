"""`shoal recover RUN_DIR`: one readable, finished RUN_DIR/run.mcap from the recorder's segments.

A recorder killed mid-run leaves run.mcap without its summary (make_reader cannot open it); a
restarted recorder writes run.<n>.mcap. Every segment is read with the streaming reader up to
its last complete chunk, the messages are merged in log-time order into a new run.mcap, and the
original segments are kept under RUN_DIR/segments/. Loses at most each crash's last chunk.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from shoal.errors import ShoalError

SEGMENT = re.compile(r"^run(?:\.(\d+))?\.mcap$")


def segments(run_dir: Path) -> list[Path]:
    found = [(int(m.group(1) or 0), p) for p in run_dir.glob("run*.mcap")
             if (m := SEGMENT.match(p.name))]
    return [p for _, p in sorted(found)]


def read_segment(path: Path) -> tuple[list[Any], list[Any], list[Any], bool, list[Any]]:
    """(schemas, channels, messages, complete, metadata and attachments) of one segment, up to
    its last whole chunk."""
    schemas, channels, messages, complete, extras = [], [], [], False, []
    with open(path, "rb") as fh:
        try:
            for rec in StreamReader(fh, skip_magic=False).records:
                kind = type(rec).__name__
                if kind == "Schema":
                    schemas.append(rec)
                elif kind == "Channel":
                    channels.append(rec)
                elif kind == "Message":
                    messages.append(rec)
                elif kind in ("Metadata", "Attachment"):
                    extras.append(rec)
                elif kind == "Footer":
                    complete = True
        except Exception:  # the cut-off tail of a crashed writer
            pass
    return schemas, channels, messages, complete, extras


def recover(run_dir: Path) -> dict[str, Any]:
    run_dir = Path(run_dir)
    parts = segments(run_dir)
    if not parts:
        raise ShoalError(f"{run_dir}: no run.mcap or run.<n>.mcap to recover")
    tmp = run_dir / "run.mcap.recovering"
    report: dict[str, Any] = {"segments": [], "messages": 0}
    with open(tmp, "wb") as out:
        writer = Writer(out, compression=CompressionType.ZSTD)
        writer.start(profile="", library="shoal recover")
        schema_ids: dict[tuple, int] = {}
        channel_ids: dict[tuple, int] = {}
        merged = []
        extras: dict[tuple[str, str], Any] = {}  # the first segment's, by kind and name
        for part in parts:
            schemas, channels, messages, complete, found = read_segment(part)
            for rec in found:
                extras.setdefault((type(rec).__name__, rec.name), rec)
            smap = {0: 0}
            for s in schemas:
                k = (s.name, s.encoding, bytes(s.data))
                if k not in schema_ids:
                    schema_ids[k] = writer.register_schema(s.name, s.encoding, s.data)
                smap[s.id] = schema_ids[k]
            cmap = {}
            for c in channels:
                k = (c.topic, c.message_encoding, smap.get(c.schema_id, 0))
                if k not in channel_ids:
                    channel_ids[k] = writer.register_channel(c.topic, c.message_encoding, k[2],
                                                             dict(c.metadata))
                cmap[c.id] = channel_ids[k]
            kept = [(m.log_time, cmap[m.channel_id], m) for m in messages if m.channel_id in cmap]
            merged.extend(kept)
            report["segments"].append({"file": part.name, "messages": len(kept),
                                       "complete": complete})
        for (kind, _name), rec in extras.items():
            if kind == "Metadata":
                writer.add_metadata(rec.name, dict(rec.metadata))
            else:
                writer.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type,
                                      rec.data)
        merged.sort(key=lambda x: x[0])
        for log_time, cid, m in merged:
            writer.add_message(cid, log_time=log_time, data=m.data, publish_time=m.publish_time)
        writer.finish()
        report["messages"] = len(merged)
    keep = run_dir / "segments"
    keep.mkdir(exist_ok=True)
    for part in parts:
        part.rename(keep / part.name)
    tmp.rename(run_dir / "run.mcap")
    return report
