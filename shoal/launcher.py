"""`shoal run`: validate a scenario, start every process of the fleet, show progress, stop
everything cleanly, and leave RUN_DIR/{run.mcap, summary.json, scenario.toml}.

Processes (each its own OS process, own process group, log in RUN_DIR/logs/<name>.log):
[router] world recorder supervisor agent-1..N [bridge]. Default topology: peers on 127.0.0.1,
everyone connects to the world's listening port and Zenoh gossip links the rest; `--router`
starts a Python Zenoh router and every other process is its client.
"""

from __future__ import annotations

import datetime as dt
import json
import os
import secrets
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from proto import Clock, DecodeError, Keys, decode
from shoal import scenario as scenario_mod
from shoal.errors import ShoalError
from shoal.summary import RunData, write_summary
from shoal.transport import ZenohBus, ZenohOptions, free_port

DEFAULT_SCENARIO = Path(__file__).resolve().parent.parent / "scenarios" / "default.toml"
AGENT_EXIT_GRACE_S = 15.0
STOP_GRACE_S = 20.0


class RunFailed(ShoalError):
    exit_code = 1


@dataclass
class Child:
    role: str
    ident: int
    argv: list[str]
    log: Path
    proc: subprocess.Popen | None = None
    stopped_by_us: bool = False

    @property
    def name(self) -> str:
        return self.role + (f"-{self.ident}" if self.ident else "")

    def start(self) -> None:
        self.log.parent.mkdir(parents=True, exist_ok=True)
        with open(self.log, "wb") as fh:
            self.proc = subprocess.Popen(self.argv, stdout=fh, stderr=subprocess.STDOUT,
                                         stdin=subprocess.DEVNULL, start_new_session=True)

    def last_error(self) -> str:
        try:
            lines = [ln for ln in self.log.read_text(errors="replace").splitlines() if ln.strip()]
        except OSError:
            return ""
        return lines[-1] if lines else ""

    def terminate(self) -> None:
        if self.proc and self.proc.poll() is None:
            self.stopped_by_us = True
            self.proc.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        if self.proc and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)

    def record(self) -> dict[str, Any]:
        return {"role": self.role, "id": self.ident, "pid": self.proc.pid if self.proc else None,
                "exit_code": self.proc.returncode if self.proc else None}


@dataclass
class RunOptions:
    scenario: Path = DEFAULT_SCENARIO
    sets: list[str] = field(default_factory=list)
    duration: float | None = None
    seed: int | None = None
    mode: str | None = None
    out: Path | None = None
    router: bool = False
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    mavlink: str | None = None
    quiet: bool = False


def make_run_dir(name: str, out: Path | None) -> tuple[str, Path]:
    stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    run_id = f"{name}-{stamp}-{secrets.token_hex(2)}"
    run_dir = out if out is not None else Path("runs") / f"{name}-{stamp}"
    if out is None and run_dir.exists():
        run_dir = Path("runs") / run_id
    run_dir.mkdir(parents=True, exist_ok=True)
    return run_id, run_dir


class Launcher:
    def __init__(self, opts: RunOptions) -> None:
        self.opts = opts
        sets = list(opts.sets)
        if opts.duration is not None:
            sets.append(f"run.duration={float(opts.duration)}")
        if opts.seed is not None:
            sets.append(f"run.seed={int(opts.seed)}")
        if opts.mode is not None:
            sets.append(f'run.mode="{opts.mode}"')
        self.scenario = scenario_mod.load(opts.scenario, sets)
        self.run_id, self.run_dir = make_run_dir(self.scenario["name"], opts.out)
        self.scenario_file = self.run_dir / "scenario.toml"
        scenario_mod.dump(self.scenario, self.scenario_file)
        self.children: list[Child] = []
        self.progress_t = 0.0
        self.final = threading.Event()

    # --- topology ---
    def zenoh_args(self, port: int) -> tuple[list[str], list[str]]:
        """(args of the first listening process, args of everyone else)."""
        extra = [a for ep in self.opts.connect for a in ("--connect", ep)]
        extra += [a for ep in self.opts.listen for a in ("--listen", ep)]
        local = f"tcp/127.0.0.1:{port}"
        if self.opts.router:
            return [], ["--zenoh-mode", "client", "--connect", local] + extra
        return ["--listen", local] + extra, ["--connect", local] + extra

    def child(self, role: str, ident: int, args: list[str]) -> Child:
        argv = [sys.executable, "-m", "shoal", *args]
        name = role + (f"-{ident}" if ident else "")
        c = Child(role, ident, argv, self.run_dir / "logs" / f"{name}.log")
        self.children.append(c)
        return c

    def plan(self) -> None:
        port = free_port()
        first, rest = self.zenoh_args(port)
        common = ["--run", self.run_id, "--scenario", str(self.scenario_file),
                  "--run-dir", str(self.run_dir)]
        if self.opts.router:
            self.child("router", 0, ["router", "--listen", f"tcp/127.0.0.1:{port}"])
            first = rest
        waits = ["--wait-for", "recorder/0", "--wait-for", "supervisor/0"]
        if self.opts.mavlink:
            waits += ["--wait-for", "bridge/mavlink"]
        self.child("world", 0, ["world", *common, *first, *waits])
        self.child("recorder", 0, ["recorder", *common, *rest])
        self.child("supervisor", 0, ["supervisor", *common, *rest])
        for vid in scenario_mod.vehicle_ids(self.scenario):
            self.child("agent", vid, ["agent", "--id", str(vid), *common, *rest])
        if self.opts.mavlink:
            from shoal.commands.bridge import bridge_argv

            self.child("bridge", 0, [*bridge_argv(self.opts.mavlink), *common, *rest])
        (self.run_dir / "run.json").write_text(json.dumps(
            {"run_id": self.run_id, "endpoint": f"tcp/127.0.0.1:{port}",
             "mode": "client" if self.opts.router else "peer"}, indent=1))
        self.watch_opts = ZenohOptions(
            mode="client" if self.opts.router else "peer",
            connect=[f"tcp/127.0.0.1:{port}", *self.opts.connect])

    # --- running ---
    def by_role(self, role: str) -> list[Child]:
        return [c for c in self.children if c.role == role]

    def on_clock(self, key: str, payload: bytes) -> None:
        try:
            msg = decode(payload, Clock)
        except DecodeError:
            return
        self.progress_t = msg.t
        if msg.final:
            self.final.set()

    def show_progress(self, wall0: float, last: list[float]) -> None:
        if self.opts.quiet:
            return
        dur = self.scenario["run"]["duration"]
        wall = time.monotonic() - wall0
        ratio = self.progress_t / wall if wall > 0 else 0.0
        line = f"sim {self.progress_t:8.1f} / {dur:g} s   x{ratio:6.1f} real time"
        if sys.stdout.isatty():
            print("\r" + line, end="", flush=True)
        elif self.progress_t >= last[0] + 0.1 * dur:
            last[0] = self.progress_t
            print(line, flush=True)

    def failed_child(self, world_done: bool) -> Child | None:
        for c in self.children:
            code = c.proc.poll() if c.proc else None
            if code is None or c.stopped_by_us:
                continue
            if code != 0:
                return c
            if c.role in ("recorder", "supervisor", "router", "bridge", "world"):
                if c.role != "world":
                    return c  # exited 0 on its own before the end: still a failure
            elif c.role == "agent" and not (world_done or self.final.is_set()):
                return c
        return None

    def run(self) -> int:
        self.plan()
        wall0 = time.monotonic()
        watcher = None
        interrupted = False
        failure: Child | None = None
        try:
            for c in self.children:
                c.start()
            (self.run_dir / "processes.json").write_text(json.dumps(
                [c.record() for c in self.children], indent=1))
            watcher = ZenohBus(self.watch_opts)
            watcher.subscribe(Keys(self.run_id).clock, self.on_clock)
            world = self.by_role("world")[0]
            last = [-1e9]
            while world.proc.poll() is None:
                failure = self.failed_child(False)
                if failure:
                    break
                self.show_progress(wall0, last)
                self.final.wait(0.2)
            if failure is None and world.proc.returncode not in (0, None):
                failure = world
            if failure is None:
                self.wait_agents()
                failure = self.failed_child(True)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            if not self.opts.quiet and sys.stdout.isatty():
                print()
            self.stop_all(failure is not None or interrupted)
            if watcher is not None:
                watcher.close()
        wall = time.monotonic() - wall0
        summary = write_summary(RunData.load(self.run_dir, self.scenario,
                                             [c.record() for c in self.children], wall))
        self.summary = summary
        if interrupted:
            print(f"shoal run: interrupted; partial results in {self.run_dir}", file=sys.stderr)
            return 130
        if failure is not None:
            code = failure.proc.returncode
            raise RunFailed(f"{failure.name} (pid {failure.proc.pid}) exited with code {code}: "
                            f"{failure.last_error() or 'no output'} (log: {failure.log}); "
                            f"results so far in {self.run_dir}")
        bad = [c for c in self.children if c.proc.returncode not in (0,)]
        if bad:
            c = bad[0]
            raise RunFailed(f"{c.name} (pid {c.proc.pid}) exited with code {c.proc.returncode}: "
                            f"{c.last_error() or 'no output'} (log: {c.log})")
        return 0

    def wait_agents(self) -> None:
        deadline = time.monotonic() + AGENT_EXIT_GRACE_S
        for c in self.by_role("agent"):
            left = max(0.0, deadline - time.monotonic())
            try:
                c.proc.wait(left)
            except subprocess.TimeoutExpired:
                pass

    def stop_all(self, abort: bool) -> None:
        """World first (it ends the clock), then agents, supervisor, bridge, recorder, router."""
        order = ["world", "agent", "supervisor", "bridge", "recorder", "router"]
        for role in order:
            group = self.by_role(role)
            for c in group:
                if abort or role not in ("world", "agent"):
                    c.terminate()
            deadline = time.monotonic() + STOP_GRACE_S
            for c in group:
                try:
                    c.proc.wait(max(0.1, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    c.kill()
                    c.proc.wait()


def print_summary(summary: dict[str, Any], run_dir: Path) -> None:
    print(f"scenario {summary['scenario']}: {summary['sim_time_s']:.1f} s simulated in "
          f"{summary['wall_time_s']:.1f} s wall (x{summary['speed_ratio']} real time in the loop)")
    for v in summary["vehicles"]:
        if v["path_error_steady_mean"] is not None:
            print(f"  vehicle {v['id']}: path error steady mean {v['path_error_steady_mean']:.3f}"
                  f" m, final {v['path_error_final']:.3f} m")
    m = summary["messages"]
    print(f"  messages: {m['published']} published, {m['received']} received, "
          f"{m['malformed_dropped']} malformed dropped")
    print(f"results: {run_dir}/ (run.mcap, summary.json, scenario.toml)")
