"""Runtime benchmark: Shoal's lockstep speed against the bare floor, measured in the same run,
and the large fleets. Prints tables and writes benchmarks/results/runtime.json.

    .venv/bin/python -m benchmarks.runtime [--duration 300] [--repeat 3] [--no-scale]

* floor (`benchmarks.floor_node`): a world and N agent processes over Shoal's Zenoh
  configuration, one msgpack message each way per vehicle and tick and one piqp solve per agent
  step, nothing else; Shoal: `shoal run` of the default scenario's PF circles (3 vehicles, and
  10 on the grid of benchmarks.fleet_scenarios) with world, supervisor, recorder and agents.
  Floor and Shoal alternate `--repeat` times; the table gives the medians and their ratio.
* scale: scenarios/circles_30, circles_50 and cmpf_auv_50 in lockstep for `--scale-duration`
  sim s: speed ratio, agent CPU per tick, peak RSS per agent.
* the in-process agent pipeline (decode, PF step, encode) and the Zenoh round trip.
Run it on an otherwise idle machine: the load average is printed and written with the results.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def floor_ratio(n: int, ticks: int) -> dict:
    """One bare-floor run: world + n agents, `ticks` lockstep ticks at 10 Hz."""
    from shoal.runtime.transport import free_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "floor.json"
        node = [sys.executable, "-m", "benchmarks.floor_node"]
        world = subprocess.Popen([*node, "world", endpoint, str(n), str(ticks), str(out)],
                                 cwd=ROOT)
        agents = [subprocess.Popen([*node, "agent", endpoint, str(i)], cwd=ROOT)
                  for i in range(1, n + 1)]
        try:
            if world.wait(600) != 0:
                raise SystemExit("floor world failed")
        finally:
            for a in agents:
                a.kill()
                a.wait()
        return json.loads(out.read_text())


def fleet_run(scenario: Path, duration: float, workdir: Path, tag: str) -> dict:
    """`shoal run` in lockstep; speed ratio, CPU per tick and memory from its summary."""
    out = workdir / tag
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "shoal", "run", str(scenario), "--duration",
                           str(duration), "--out", str(out), "--quiet"], capture_output=True,
                          text=True, cwd=ROOT)
    wall = time.monotonic() - t0
    if proc.returncode != 0:
        raise SystemExit(f"benchmark run failed: {proc.stderr.strip()}")
    s = json.loads((out / "summary.json").read_text())
    stats = {f.stem: json.loads(f.read_text()) for f in (out / "stats").glob("*.json")}
    ticks = s["sim_time_s"] * 10.0
    agent_cpu = [v["cpu_s"] for k, v in stats.items() if k.startswith("agent")]
    return {"scenario": s["scenario"], "vehicles": len(agent_cpu), "sim_time_s": s["sim_time_s"],
            "speed_ratio": s["speed_ratio"], "wall_time_s": round(wall, 2),
            "processes": len(s["processes"]),
            "agent_cpu_ms_per_tick": round(1e3 * float(np.mean(agent_cpu)) / ticks, 3),
            "cpu_ms_per_tick": {k: round(1e3 * v["cpu_s"] / ticks, 3) for k, v in stats.items()
                                if not k.startswith("agent")},
            "agent_max_rss_mb": s["memory"]["agent_max_rss_mb"],
            "wait_timeouts_total": s["lockstep"]["wait_timeouts_total"],
            "late_commands_total": s["deadline"]["late_commands_total"]}


def scenario_with(n: int, workdir: Path) -> Path:
    """The default scenario (n = 3) or the circles grid of benchmarks.fleet_scenarios."""
    if n == 3:
        return ROOT / "scenarios" / "default.toml"
    from benchmarks.fleet_scenarios import circles, write

    path = workdir / f"circles_{n}.toml"
    write(path, circles(n))
    return path


def floor_vs_shoal(n: int, duration: float, repeat: int, workdir: Path) -> dict:
    floors, shoals = [], []
    scenario = scenario_with(n, workdir)
    for r in range(repeat):
        floors.append(floor_ratio(n, int(duration * 10))["speed_ratio"])
        shoals.append(fleet_run(scenario, duration, workdir, f"n{n}r{r}"))
    floor = float(np.median(floors))
    shoal = float(np.median([s["speed_ratio"] for s in shoals]))
    return {"vehicles": n, "floor_speed_ratio": round(floor, 2), "floor_runs": floors,
            "shoal_speed_ratio": round(shoal, 2),
            "shoal_runs": [s["speed_ratio"] for s in shoals], "shoal_over_floor":
            round(shoal / floor, 3), "shoal_detail": shoals[-1]}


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
    from shoal.runtime.transport import ZenohBus, ZenohOptions, free_port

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
    ap.add_argument("--duration", type=float, default=300.0, help="sim s per floor/Shoal run")
    ap.add_argument("--repeat", type=int, default=3, help="floor/Shoal pairs per fleet size")
    ap.add_argument("--scale-duration", type=float, default=120.0,
                    help="sim s per large-fleet run")
    ap.add_argument("--no-scale", action="store_true", help="skip the 30 and 50 vehicle runs")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "runtime.json")
    args = ap.parse_args()
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        pairs = [floor_vs_shoal(n, args.duration, args.repeat, work) for n in (3, 10)]
        scale = [] if args.no_scale else [
            fleet_run(ROOT / "scenarios" / f"{name}.toml", args.scale_duration, work, name)
            for name in ("circles_30", "circles_50", "cmpf_auv_50")]
    step = agent_step_us()
    rtt = zenoh_rtt()
    load1 = os.getloadavg()
    print(f"load average before / after: {load0[0]:.2f} / {load1[0]:.2f}")
    print(f"{'vehicles':>8} {'floor x':>8} {'shoal x':>8} {'shoal/floor':>11}   "
          "runs (floor | shoal)")
    for p in pairs:
        print(f"{p['vehicles']:>8} {p['floor_speed_ratio']:>8} {p['shoal_speed_ratio']:>8} "
              f"{p['shoal_over_floor']:>11}   {p['floor_runs']} | {p['shoal_runs']}")
    if scale:
        print(f"{'scenario':>12} {'vehicles':>8} {'sim s':>6} {'speed x':>8} "
              f"{'agent cpu ms/tick':>17} {'agent RSS MB':>12} {'waits timed out':>15}")
        for f in scale:
            print(f"{f['scenario']:>12} {f['vehicles']:>8} {f['sim_time_s']:>6.0f} "
                  f"{f['speed_ratio']:>8} {f['agent_cpu_ms_per_tick']:>17} "
                  f"{f['agent_max_rss_mb']:>12} {f['wait_timeouts_total']:>15}")
    print(f"agent control step (in-process): controller {step['controller_step_us_p50']} us, "
          f"decode+step+encode {step['pipeline_us_p50']} us p50 / {step['pipeline_us_p99']} us p99")
    print(f"zenoh round trip between two processes: {rtt['rtt_us_p50']} us p50, "
          f"{rtt['rtt_us_p99']} us p99 ({rtt['samples']} samples)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"load_average": [load0[0], load1[0]], "floor_vs_shoal": pairs,
                                    "scale": scale, "agent_step": step, "zenoh_rtt": rtt},
                                   indent=2))
    print(f"written {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
