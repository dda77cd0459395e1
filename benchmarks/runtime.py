"""Runtime benchmark: lockstep speed ratio of the default scenario (3 and 10 vehicles, real
processes over Zenoh), agent compute time per control step, Zenoh round trip between two
processes. Prints a table and writes benchmarks/results/runtime.json.

    .venv/bin/python -m benchmarks.runtime [--duration 600] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def fleet_ratio(n: int, duration: float, workdir: Path) -> dict:
    """Run the default scenario (or an n-vehicle variant) and read speed_ratio from summary."""
    from shoal import scenario as sc_mod

    base = sc_mod.load(ROOT / "scenarios" / "default.toml")
    if n != len(base["vehicles"]):
        vehicles = []
        for i in range(n):
            a = 2 * math.pi * i / n
            c = [40 * math.cos(a), 40 * math.sin(a)]
            vehicles.append({"id": i + 1, "start": [c[0] + 12, c[1], 1.0],
                             "path": {"kind": "circle", "center": c, "radius": 10.0}})
        base["vehicles"] = vehicles
        base["name"] = f"default{n}"
    path = workdir / f"bench{n}.toml"
    sc_mod.dump(base, path)
    out = workdir / f"run{n}"
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "shoal", "run", str(path), "--duration",
                           str(duration), "--out", str(out), "--quiet"], capture_output=True,
                          text=True, cwd=ROOT)
    wall = time.monotonic() - t0
    if proc.returncode != 0:
        raise SystemExit(f"benchmark run failed: {proc.stderr.strip()}")
    s = json.loads((out / "summary.json").read_text())
    stats = {f.stem: json.loads(f.read_text()) for f in (out / "stats").glob("*.json")}
    ticks = duration * s.get("control_rate", 10.0)
    agent_cpu = [v["cpu_s"] for k, v in stats.items() if k.startswith("agent")]
    return {"vehicles": n, "sim_time_s": s["sim_time_s"], "speed_ratio": s["speed_ratio"],
            "wall_time_s": round(wall, 2), "processes": len(s["processes"]),
            "agent_cpu_ms_per_tick": round(1e3 * float(np.mean(agent_cpu)) / ticks, 3)}


def agent_step_us(samples: int = 3000) -> dict:
    """In-process cost of one agent control step: decode state, PF step, encode 2 messages."""
    from agents.controller import Observation
    from agents.controllers import make_controller
    from proto import Command, Diagnostics, VehicleState, decode, encode
    from shoal import scenario as sc_mod

    sc = sc_mod.load(ROOT / "scenarios" / "default.toml")
    ctrl = make_controller(sc["vehicles"][0], sc, "vehicles[0]")
    payload = encode(VehicleState(id=1, tick=1, t=0.1, pose=[12.0, -3.0, 1.2], vel=[1.0, 0.0]))
    times_step, times_all = [], []
    for k in range(samples):
        t0 = time.perf_counter()
        msg = decode(payload, VehicleState)
        obs = Observation(t=k * 0.1, dt=0.1, tick=k, pose=np.asarray(msg.pose),
                          vel=np.asarray(msg.vel))
        t1 = time.perf_counter()
        out = ctrl.step(obs)
        t2 = time.perf_counter()
        encode(Command(id=1, tick=k, u=[float(out.u[0]), float(out.u[1])]))
        encode(Diagnostics(id=1, tick=k, t=obs.t, values=dict(out.values)))
        t3 = time.perf_counter()
        times_step.append(t2 - t1)
        times_all.append(t3 - t0)
    return {"controller_step_us_p50": round(1e6 * float(np.median(times_step)), 1),
            "pipeline_us_p50": round(1e6 * float(np.median(times_all)), 1),
            "pipeline_us_p99": round(1e6 * float(np.percentile(times_all, 99)), 1)}


def zenoh_rtt(samples: int = 2000) -> dict:
    from shoal.transport import ZenohBus, ZenohOptions, free_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    pong = subprocess.Popen([sys.executable, "-m", "benchmarks.pong", endpoint, "120"],
                            cwd=ROOT)
    try:
        bus = ZenohBus(ZenohOptions(connect=[endpoint]))
        alive, got = threading.Event(), threading.Event()
        bus.watch_alive("bench/alive/**", lambda k, up: alive.set() if up else None)
        bus.subscribe("bench/pong", lambda k, p: got.set())
        if not alive.wait(20):
            raise SystemExit("pong process never came up")
        rtts = []
        for i in range(samples + 100):
            got.clear()
            t0 = time.perf_counter()
            bus.publish("bench/ping", b"x" * 72)
            if not got.wait(2.0):
                continue
            if i >= 100:  # warm-up
                rtts.append(time.perf_counter() - t0)
        bus.close()
    finally:
        pong.kill()
        pong.wait()
    r = np.asarray(rtts) * 1e6
    return {"samples": int(r.size), "rtt_us_p50": round(float(np.median(r)), 1),
            "rtt_us_p99": round(float(np.percentile(r, 99)), 1)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=600.0, help="sim s per fleet run")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "runtime.json")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        fleets = [fleet_ratio(n, args.duration, Path(tmp)) for n in (3, 10)]
    step = agent_step_us()
    rtt = zenoh_rtt()
    print(f"{'vehicles':>8} {'processes':>9} {'sim s':>7} {'wall s':>7} {'speed ratio':>11} "
          f"{'agent cpu ms/tick':>17}")
    for f in fleets:
        print(f"{f['vehicles']:>8} {f['processes']:>9} {f['sim_time_s']:>7.0f} "
              f"{f['wall_time_s']:>7.1f} {f['speed_ratio']:>11} {f['agent_cpu_ms_per_tick']:>17}")
    print(f"agent control step (in-process): controller {step['controller_step_us_p50']} us, "
          f"decode+step+encode {step['pipeline_us_p50']} us p50 / {step['pipeline_us_p99']} us p99")
    print(f"zenoh round trip between two processes: {rtt['rtt_us_p50']} us p50, "
          f"{rtt['rtt_us_p99']} us p99 ({rtt['samples']} samples)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"fleet": fleets, "agent_step": step, "zenoh_rtt": rtt},
                                   indent=2))
    print(f"written {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
