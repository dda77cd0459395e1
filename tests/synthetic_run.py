"""A small fake run directory (run.mcap, scenario.toml, summary.json) written the way the
recorder writes: one msgpack channel per Zenoh key (no schema, log_time = sim time ns) plus the
Foxglove json channels of FoxgloveConverter. Used by the MCAP, plot and report tests."""

from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path

from mcap.writer import Writer

from proto import (
    Clock,
    Command,
    Diagnostics,
    Event,
    Keys,
    Obstacles,
    PathInfo,
    Priorities,
    TargetState,
    VehicleState,
    encode,
)
from shoal.foxglove.channels import FoxgloveConverter, JsonChannels
from shoal.recorder.process import write_header
from shoal.scenario import dump, load

SCENARIO = """
name = "synthetic"
[run]
duration = 6.0
control_rate = 10.0
physics_rate = 50.0
[world]
v_max = 1.5
omega_max = 0.8
[controller]
name = "pf"
[[vehicles]]
id = 1
start = [10.0, 0.0, 1.57]
path = { kind = "circle", center = [0.0, 0.0], radius = 10.0 }
[[vehicles]]
id = 2
type = "vessel"
start = [0.0, -5.0, 0.0]
path = { kind = "line", start = [0.0, -5.0], end = [30.0, -5.0] }
[[vehicles]]
id = 3
type = "road"
start = [0.0, 5.0, 0.0]
path = { kind = "line", start = [0.0, 5.0], end = [30.0, 5.0] }
[[lanes]]
control_points = [[0.0, 8.0], [10.0, 8.0], [20.0, 8.0], [30.0, 8.0]]
[[targets]]
id = 1
start = [0.0, 0.0, 0.0]
"""
RUN = "syn"
VALUES = ("path_error", "gamma", "v_r", "g_e", "g_omega", "d_hat_x", "d_hat_y",
          "barrier_min_vehicle", "barrier_min_lane", "consensus_error")


def pose(vid: int, t: float) -> list[float]:
    if vid == 1:
        a = 0.1 * t
        return [10.0 * math.cos(a), 10.0 * math.sin(a), a + math.pi / 2]
    return [t, -5.0 if vid == 2 else 5.0, 0.0]


def write_run(run_dir: Path, duration: float = 6.0, rate: float = 10.0,
              values: tuple[str, ...] = VALUES, chunk_size: int = 1 << 20) -> Counter:
    """Write the run (Diagnostics carrying `values`); returns messages written per topic."""
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "scenario.src.toml").write_text(SCENARIO)
    scenario = load(run_dir / "scenario.src.toml")
    dump(scenario, run_dir / "scenario.toml")
    keys, conv, counts = Keys(RUN), FoxgloveConverter(scenario), Counter()
    with open(run_dir / "run.mcap", "wb") as fh:
        writer = Writer(fh, chunk_size=chunk_size)
        writer.start(profile="", library="shoal-test")
        write_header(writer, RUN, scenario, 1_700_000_000_000_000_000)
        raw: dict[str, int] = {}
        json_channels = JsonChannels(writer)
        wall = 1_700_000_000_000_000_000

        def put(key: str, msg, t: float) -> None:
            nonlocal wall
            wall += 1000
            if key not in raw:
                raw[key] = writer.register_channel(topic=key, message_encoding="msgpack",
                                                   schema_id=0)
            log_time = int(round(t * 1e9))
            writer.add_message(channel_id=raw[key], log_time=log_time, publish_time=wall,
                               data=encode(msg))
            counts[key] += 1
            for topic, schema, payload in conv.convert(key, msg, t):
                json_channels.write(topic, schema, payload, log_time, wall)
                counts[topic] += 1

        n = int(round(duration * rate))
        put(keys.events, Event(t=0.0, level="info", source="launcher", text="run started"), 0.0)
        for tick in range(n + 1):
            t = tick / rate
            states = [VehicleState(id=vid, tick=tick, t=t, pose=pose(vid, t),
                                   vel=[1.0, 0.1 if vid == 1 else 0.0]) for vid in (1, 2, 3)]
            targets = [TargetState(id=1, t=t, pose=[20.0 + t, 0.0, 0.0])] \
                if tick % int(rate) == 0 else []
            detections = [Obstacles(t=t, ids=[7], corners=[[14, 1], [16, 1], [16, 2], [14, 2]],
                                    observer=1)] if tick % 2 == 0 else []
            put(keys.clock, Clock(tick=tick, t=t, dt=1 / rate, states=states, targets=targets,
                                  detections=detections), t)
            for vid in (1, 2, 3):
                v = min(1.5, 0.5 + 0.4 * t)  # saturates at v_max = 1.5 after 2.5 s
                diag = {name: math.exp(-0.3 * t) * (vid + i) for i, name in enumerate(values)}
                if "gamma" in diag:
                    diag["gamma"] = t * (1.0 + 0.05 * vid)
                put(keys.cmd(vid), Command(id=vid, tick=tick, u=[v, 0.1], diag=Diagnostics(
                    id=vid, tick=tick, t=t, values=diag, qp_status="solved",
                    qp_solve_us=20.0 + vid)), t)
            if tick % int(rate) == 0:
                for vid in (1, 2, 3):
                    put(keys.path(vid), PathInfo(id=vid, t=t, gamma=t, gamma_dot=1.0,
                                                 pose=pose(vid, t), u=[1.0, 0.0]), t)
                put(keys.priorities, Priorities(t=t, priorities={"1": 3, "2": 2, "3": 1}), t)
        put(keys.events, Event(t=duration, level="warning", source="vehicle/2",
                               text="QP infeasible, fallback"), duration)
        writer.finish()
    (run_dir / "summary.json").write_text(json.dumps({
        "run": RUN, "scenario": "synthetic", "duration": duration,
        "vehicles": [{"id": v, "path_error_final": 0.01 * v, "path_error_steady_mean": 0.05 * v,
                      "path_error_max": 0.5 * v, "chattering": {"v": 0.001 * v}}
                     for v in (1, 2, 3)]}))  # the shape of shoal.results.summary (docs/summary.md)
    return counts
