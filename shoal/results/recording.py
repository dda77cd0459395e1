"""Read a run's recording (RUN_DIR/run.mcap) into numpy arrays per vehicle and series.

Only the raw msgpack channels are read (topic = Zenoh key), each payload decoded and validated
with `proto.decode`; the Foxglove json channels are ignored. A recording whose writer crashed
(no summary section) is read with the streaming reader up to its last complete chunk.

    rec = load_recording("runs/r1")           # or the .mcap path itself
    rec.states[1].x, rec.states[1].t          # arrays of vehicle 1's measured poses
    rec.diagnostics[2].values["path_error"]   # NaN where a message did not carry the key
"""

from __future__ import annotations

import math
import tomllib
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

from proto import (
    Clock,
    Command,
    DecodeError,
    Diagnostics,
    Event,
    Message,
    Obstacles,
    PathInfo,
    Priorities,
    TargetState,
    VehicleState,
    decode,
)
from shoal.errors import ShoalError


@dataclass
class States:
    """Measured poses of one vehicle: t, x (east), y (north), psi, and vel = [v0, v1]."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    psi: np.ndarray
    vel: np.ndarray  # (n, 2)


@dataclass
class Commands:
    t: np.ndarray  # sim time the command was recorded at (log time)
    u: np.ndarray  # (n, 2): [v_f, omega] or [ux, uy]
    fallback: np.ndarray  # bool


@dataclass
class DiagSeries:
    t: np.ndarray
    values: dict[str, np.ndarray]  # name -> array aligned with t (NaN where absent)
    qp_status: list[str]
    qp_solve_us: np.ndarray


@dataclass
class PathSeries:
    t: np.ndarray
    gamma: np.ndarray
    gamma_dot: np.ndarray


@dataclass
class TargetSeries:
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    psi: np.ndarray


@dataclass
class Recording:
    states: dict[int, States] = field(default_factory=dict)
    commands: dict[int, Commands] = field(default_factory=dict)
    diagnostics: dict[int, DiagSeries] = field(default_factory=dict)
    paths: dict[int, PathSeries] = field(default_factory=dict)
    targets: dict[int, TargetSeries] = field(default_factory=dict)
    obstacles: dict[int, np.ndarray] = field(default_factory=dict)  # id -> latest (4, 2)
    priorities: list[tuple[float, dict[str, int]]] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    decode_errors: int = 0
    truncated: bool = False  # the file was not finished (read up to the last chunk)

    def vehicle_ids(self) -> list[int]:
        return sorted(set(self.states) | set(self.diagnostics) | set(self.commands))

    def value_names(self) -> set[str]:
        return {name for d in self.diagnostics.values() for name in d.values}

    def has_value(self, name: str) -> bool:
        return any(name in d.values and np.isfinite(d.values[name]).any()
                   for d in self.diagnostics.values())


def _raw_messages(path: Path) -> tuple[list[tuple[str, int, bytes]], bool]:
    """(topic, log_time ns, data) of every msgpack message, and whether the file was cut."""
    out: list[tuple[str, int, bytes]] = []
    with open(path, "rb") as fh:
        try:
            reader = make_reader(fh)
            for _schema, channel, message in reader.iter_messages(log_time_order=True):
                if channel.message_encoding == "msgpack":
                    out.append((channel.topic, message.log_time, message.data))
            return out, False
        except Exception:  # no summary / footer: an unfinished file
            pass
    out.clear()
    channels: dict[int, Any] = {}
    with open(path, "rb") as fh:
        try:
            for record in StreamReader(fh, skip_magic=False).records:
                kind = type(record).__name__
                if kind == "Channel":
                    channels[record.id] = record
                elif kind == "Message":
                    ch = channels.get(record.channel_id)
                    if ch is not None and ch.message_encoding == "msgpack":
                        out.append((ch.topic, record.log_time, record.data))
        except Exception:  # the cut-off tail
            pass
    out.sort(key=lambda m: m[1])
    return out, True


def load_recording(path: str | Path) -> Recording:
    """Load RUN_DIR/run.mcap (or an .mcap path). Raises ShoalError if it cannot be read."""
    path = Path(path)
    if path.is_dir():
        path = path / "run.mcap"
    if not path.is_file():
        raise ShoalError(f"{path}: no recording")
    try:
        raw, truncated = _raw_messages(path)
    except OSError as exc:
        raise ShoalError(f"{path}: cannot read: {exc.strerror}") from None
    rec = Recording(truncated=truncated)
    states: dict[int, list] = defaultdict(list)
    cmds: dict[int, list] = defaultdict(list)
    diags: dict[int, list[Diagnostics]] = defaultdict(list)
    paths: dict[int, list] = defaultdict(list)
    targets: dict[int, list] = defaultdict(list)
    def fold(msg: Message, log_time: int) -> None:
        if isinstance(msg, Clock):  # a tick's Clock holds its measurements
            for part in (*msg.states, *msg.targets, *msg.detections):
                fold(part, log_time)
        elif isinstance(msg, VehicleState):
            states[msg.id].append((msg.t, *msg.pose, *msg.vel))
        elif isinstance(msg, Command):
            cmds[msg.id].append((log_time / 1e9, *msg.u, msg.fallback))
            if msg.diag is not None:  # and a Command its step's diagnostics
                diags[msg.id].append(msg.diag)
        elif isinstance(msg, Diagnostics):
            diags[msg.id].append(msg)
        elif isinstance(msg, PathInfo):
            paths[msg.id].append((msg.t, msg.gamma, msg.gamma_dot))
        elif isinstance(msg, TargetState):
            targets[msg.id].append((msg.t, *msg.pose))
        elif isinstance(msg, Obstacles):
            for i, oid in enumerate(msg.ids):
                rec.obstacles[oid] = np.asarray(msg.corners[4 * i:4 * i + 4], float)
        elif isinstance(msg, Priorities):
            rec.priorities.append((msg.t, dict(msg.priorities)))
        elif isinstance(msg, Event):
            rec.events.append(msg)

    for _topic, log_time, data in raw:
        try:
            msg = decode(data)
        except DecodeError:
            rec.decode_errors += 1
            continue
        fold(msg, log_time)
    for vid, rows in states.items():
        a = np.array(rows, float)
        rec.states[vid] = States(a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4:6])
    for vid, rows in cmds.items():
        a = np.array(rows, float)
        rec.commands[vid] = Commands(a[:, 0], a[:, 1:3], a[:, 3].astype(bool))
    for vid, msgs in diags.items():
        names = sorted({k for m in msgs for k in m.values})
        rec.diagnostics[vid] = DiagSeries(
            np.array([m.t for m in msgs]),
            {k: np.array([m.values.get(k, math.nan) for m in msgs]) for k in names},
            [m.qp_status for m in msgs], np.array([m.qp_solve_us for m in msgs]))
    for vid, rows in paths.items():
        a = np.array(rows, float)
        rec.paths[vid] = PathSeries(a[:, 0], a[:, 1], a[:, 2])
    for tid, rows in targets.items():
        a = np.array(rows, float)
        rec.targets[tid] = TargetSeries(a[:, 0], a[:, 1], a[:, 2], a[:, 3])
    return rec


def load_scenario(run_dir: str | Path) -> dict[str, Any]:
    """The resolved scenario the run used (RUN_DIR/scenario.toml), or {} if absent."""
    path = Path(run_dir) / "scenario.toml"
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        return {}
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ShoalError(f"{path}: cannot read: {exc}") from None
