"""Flood benchmark: a live 2-vehicle fleet under an unpaced flood of valid-looking and malformed
messages on every key a fleet user may put on (fleet/fuzz.py `flood`), from a process on the bus,
then stopped with SIGINT while the flood goes on. Prints per process: messages arrived, used,
dropped (by cause), whether every arrival is accounted, its stop time and exit code; the world's
ticks, lockstep timeouts and late commands; the flood's rate. Writes benchmarks/results/flood.json.

    .venv/bin/python -m benchmarks.flood [--seconds 60] [--rate 14000 | 0] [--mode lockstep]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent


def watch_exits(pids: dict[str, int], t0: list[float], gone: dict[str, float],
                done: threading.Event) -> None:
    """Poll /proc until every pid is gone; gone[name] = seconds after t0[0] (the SIGINT) it
    was last seen alive (a measurement: 10 ms resolution)."""
    while not done.is_set() and len(gone) < len(pids):
        for name, pid in pids.items():
            if name not in gone and _zombie(pid):  # -1: it was gone before the SIGINT
                gone[name] = time.monotonic() - t0[0] if t0[0] else -1.0
        time.sleep(0.01)


def _zombie(pid: int) -> bool:
    """Gone or a zombie (exited, not yet reaped)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(") ", 1)[1][0] == "Z"
    except (OSError, IndexError):
        return True


def run(out: Path, seconds: float, rate: float | None, mode: str,
        scenario: Path) -> dict[str, Any]:
    sys.path.insert(0, str(ROOT / "tests"))
    import zenoh
    from fleet import fleet_session, reap, run_info, start_fleet, wait_for

    from proto import Keys
    from shoal.fleet.fuzz import (
        accounts,
        clock_ticks,
        flood,
        flood_pool,
        flood_targets,
        path_listeners,
        subscriptions,
    )
    from shoal.fleet.launcher import STOP_GRACE_S
    from shoal.runtime.transport import _matches
    from shoal.scenario import load

    sc = load(scenario)
    ids = [v["id"] for v in sc["vehicles"]]
    proc = start_fleet(out, str(scenario), "--duration", "100000", "--mode", mode)
    try:
        info = run_info(out)
        keys = Keys(info["run_id"])
        bus = fleet_session(info, ids)
        ticks: list[int] = []
        bus.subscribe(keys.clock, clock_ticks(ticks))
        # Zenoh's own loss: with BLOCK puts (ZenohBus) a message is lost only with a link that
        # closes (its queue dropped: wait_before_close); the wheel has no message statistics
        links_closed: list[float] = []
        listener = bus.session.info.declare_link_events_listener(
            lambda ev: ev.kind == zenoh.SampleKind.DELETE and links_closed.append(
                time.monotonic()))
        wait_for(lambda: len(ticks) > 20, "the fleet to be under way")
        pids = {f"{p['role']}-{p['id']}" if p["id"] else p["role"]: p["pid"]
                for p in json.loads((out / "processes.json").read_text())}
        pids["launcher"] = proc.pid
        pool = flood_pool(flood_targets(keys, ids, bool(sc["priorities"])), ids, seed=1)
        peers = [len(list(bus.session.info.peers_zid()))]
        tick0, wall0 = ticks[-1], time.monotonic()
        t_sigint = [0.0]
        gone: dict[str, float] = {}
        done = threading.Event()
        watcher = threading.Thread(target=watch_exits, args=(pids, t_sigint, gone, done),
                                   daemon=True)
        watcher.start()
        # the flood goes on through the stop: SIGINT after `seconds`, flood until all is gone
        flooding = {"until": time.monotonic() + seconds}

        def stop_when_due() -> bool:
            if not t_sigint[0] and time.monotonic() >= flooding["until"]:
                t_sigint[0] = time.monotonic()
                ticks_at_stop.append(ticks[-1])
                puts[1] = puts[0]
                peers.append(len(list(bus.session.info.peers_zid())))
                proc.send_signal(signal.SIGINT)
            return proc.poll() is not None

        ticks_at_stop: list[int] = []
        puts = [0, 0]  # messages put so far, and by the SIGINT

        by_key_at_stop: dict[str, int] = {}

        def put(key: str, payload: bytes) -> None:
            puts[0] += 1
            if not t_sigint[0]:
                by_key_at_stop[key] = by_key_at_stop.get(key, 0) + 1
            bus.publish(key, payload)

        result = flood(put, pool, seconds + 4 * STOP_GRACE_S, rate, stop=stop_when_due)
        flood_wall = (t_sigint[0] or time.monotonic()) - wall0
        _, stderr = proc.communicate(timeout=6 * STOP_GRACE_S)
        stop_s = time.monotonic() - t_sigint[0]
        done.set()
        watcher.join()
        listener.undeclare()
        bus.close()
    finally:
        orphans = reap(proc, out)
    s = json.loads((out / "summary.json").read_text())
    world = json.loads((out / "stats" / "world.json").read_text())
    acc = accounts(out / "stats")
    procs = {f"{p['role']}-{p['id']}" if p["id"] else p["role"]: p for p in s["processes"]}
    subs = subscriptions(keys, bool(sc["priorities"]), path_listeners(sc) > 0, ids)
    for name, a in acc.items():  # flood messages put on its keys before the SIGINT that never
        # reached it: lost inside Zenoh (a lower bound: honest traffic on the same keys and the
        # flood during the stop, until the process stopped listening, are not subtracted)
        flood_to_it = sum(n for key, n in by_key_at_stop.items()
                          if any(_matches(e, key) for e in subs[name.split("-")[0]]))
        a["flood_sent_to_it"] = flood_to_it
        a["lost_in_zenoh_at_least"] = max(0, flood_to_it - a["arrived"])
    return {
        "mode": mode, "scenario": str(scenario), "flood_seconds": round(flood_wall, 1),
        "sent": result["total"], "sent_before_stop": puts[1],
        "rate_per_s": round(puts[1] / flood_wall) if flood_wall > 0 else None,
        "sent_after_stop": result["total"] - puts[1],
        "sent_by_key": {k.split("/", 2)[2]: n for k, n in result["sent"].items()},
        "ticks_before_flood": tick0, "ticks_at_stop": ticks_at_stop[0] if ticks_at_stop else None,
        "ticks_per_s_in_flood": round(((ticks_at_stop or [tick0])[0] - tick0) / flood_wall, 1)
        if flood_wall > 0 else None,
        "links_closed_before_stop": sum(t < t_sigint[0] for t in links_closed),
        "flooder_peers_before_after": peers,
        "lockstep_timeouts": world.get("lockstep_timeouts"),
        "late_commands": world.get("late_commands"),
        "failsafe_events": world.get("failsafe_events"),
        "deadline": world.get("deadline"),
        "launcher_exit": proc.returncode, "launcher_stop_s": round(stop_s, 2),
        "stop_grace_s": STOP_GRACE_S, "orphans": orphans, "stderr_tail": stderr[-500:],
        "processes": {name: {"exit_code": p["exit_code"], "stop_s": gone.get(name),
                             "stats_written": name in acc, **acc.get(name, {})}
                      for name, p in procs.items()},
        "load": os.getloadavg(),
    }


def print_table(r: dict[str, Any]) -> None:
    print(f"flood: {r['sent_before_stop']} messages in {r['flood_seconds']} s before the stop "
          f"({r['rate_per_s']}/s), {r['sent_after_stop']} more during the stop, mode "
          f"{r['mode']}; ticks {r['ticks_before_flood']} -> "
          f"{r['ticks_at_stop']} ({r['ticks_per_s_in_flood']}/s), lockstep timeouts "
          f"{r['lockstep_timeouts']}, late commands {r['late_commands']}, failsafes "
          f"{r['failsafe_events']}, flooder links closed before the stop "
          f"{r['links_closed_before_stop']}, its peers before/at the stop "
          f"{r['flooder_peers_before_after']}")
    cols = ("flood_sent_to_it", "arrived", "used", "rejected", "undecodable",
            "malformed_before_decode", "inbox_dropped", "left_at_stop", "lost_in_zenoh_at_least")
    print(f"{'process':<12} " + " ".join(f"{c[:12]:>12}" for c in cols)
          + f" {'balanced':>8} {'stop_s':>7} {'exit':>5}")
    for name, p in r["processes"].items():
        stop = "-" if p["stop_s"] is None else f"{p['stop_s']:.2f}"
        print(f"{name:<12} " + " ".join(f"{p.get(c, '-'):>12}" for c in cols)
              + f" {str(p.get('balanced', '-')):>8} {stop:>7} {p['exit_code']!s:>5}")
    print(f"launcher: exit {r['launcher_exit']}, stopped {r['launcher_stop_s']} s after SIGINT "
          f"(grace {r['stop_grace_s']} s per group), orphans {r['orphans']}; "
          f"load {tuple(round(x, 2) for x in r['load'])}")


def main() -> int:
    from shoal.fleet.fuzz import two_vehicle_scenario

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="wall s of flood before SIGINT")
    ap.add_argument("--rate", type=float, default=14_000.0,
                    help="messages/s at most (default 14000; 0: as fast as the puts go)")
    ap.add_argument("--mode", default="lockstep", choices=("lockstep", "realtime"))
    ap.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "default.toml",
                    help="its first two vehicles are flown")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "flood.json")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        scenario = two_vehicle_scenario(args.scenario, Path(tmp) / "flood2.toml")
        r = run(Path(tmp) / "run", args.seconds, args.rate or None, args.mode, scenario)
    print_table(r)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(r, indent=1))
    ok = all(p["exit_code"] == 0 and p.get("balanced") for p in r["processes"].values())
    return 0 if ok and r["launcher_exit"] == 130 and not r["orphans"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
