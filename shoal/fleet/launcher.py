"""`shoal run`: validate a scenario, start every process of the fleet, show progress, stop
everything cleanly, and leave RUN_DIR/{run.mcap, summary.json, scenario.toml}.

Processes (each its own OS process, own process group, log in RUN_DIR/logs/<name>.log):
[router] world recorder supervisor agent-1..N [bridge] [foxglove] (the bridges: MAVLink and the
live Foxglove bridge). Default topology: peers on 127.0.0.1, everyone connects to the world's
listening port and Zenoh gossip links the rest; `--router` starts a Python Zenoh router and
every other process is its client, authenticated with per-run credentials and limited by access
control generated from the scenario (shoal/fleet/security.py); `--routers 2` starts a second router,
connected to the first through a relay the `router_link` fault can cut (shoal/fleet/router_link.py),
and splits the processes between them as two hosts would (docs/deployment.md). Faults
(`[[faults]]`, `--fault`) are injected at sim time and killed processes restarted by the
`[restart]` policy (shoal/fleet/faults.py, docs/faults.md); a killed router is always restarted.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import json
import os
import queue
import secrets
import signal
import socket
import subprocess
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from proto import Clock, DecodeError, Keys, decode
from shoal import scenario as scenario_mod
from shoal.errors import ShoalError
from shoal.fleet import security
from shoal.fleet.faults import (
    AGENT_WORLD_GRACE_S,
    LAUNCHER_KINDS,
    ROUTERS,
    faults_from_scenario,
    link_overrides,
    parse_cli_fault,
)
from shoal.fleet.injector import FaultInjector
from shoal.fleet.router_link import LinkRelay
from shoal.mavlink.geo import origin_of, parse_origin
from shoal.net import links_from_scenario
from shoal.results.summary import RunData, write_summary
from shoal.runtime.inbox import take
from shoal.runtime.node import INCARNATION_ENV
from shoal.runtime.transport import ZenohBus, ZenohOptions, free_port

DEFAULT_SCENARIO = scenario_mod.DEFAULT_SCENARIO  # the shipped default.toml
AGENT_EXIT_GRACE_S = 15.0
STOP_GRACE_S = 20.0


FINAL_GRACE_S = 2.0  # wall s between an agent's exit on the final Clock and the launcher's view
BRIDGES = ("bridge", "foxglove")  # viewers: one that dies mid-run is warned about, not fatal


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
    injected: bool = False  # killed by a fault: its exit is expected
    frozen: bool = False
    incarnation: int = 0
    history: list[dict[str, Any]] = field(default_factory=list)  # earlier incarnations
    home: str = ""  # two routers: the router this process is a client of

    @property
    def name(self) -> str:
        return self.role + (f"-{self.ident}" if self.ident else "")

    def start(self, extra: list[str] | None = None) -> None:
        self.log.parent.mkdir(parents=True, exist_ok=True)
        env = {**os.environ, INCARNATION_ENV: str(self.incarnation)}
        with open(self.log, "wb") as fh:
            self.proc = subprocess.Popen([*self.argv, *(extra or [])], stdout=fh,
                                         stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                         start_new_session=True, env=env)

    def signal_group(self, sig: int) -> None:
        if self.proc and self.proc.poll() is None:
            os.killpg(self.proc.pid, sig)

    def restart(self, extra: list[str] | None = None) -> None:
        """A new incarnation: own log (logs/<name>@<n>.log) and own stats/series files."""
        self.history.append(self.record())
        self.incarnation += 1
        self.log = self.log.with_name(f"{self.name}@{self.incarnation}.log")
        self.start(extra)
        # only now: until self.proc is the new process, the old one's exit is an injected one
        self.injected = self.frozen = False

    def last_error(self) -> str:
        try:
            lines = [ln for ln in self.log.read_text(errors="replace").splitlines() if ln.strip()]
        except OSError:
            return ""
        return lines[-1] if lines else ""

    def terminate(self) -> None:
        if self.proc and self.proc.poll() is None:
            self.stopped_by_us = True
            if self.frozen:
                self.signal_group(signal.SIGCONT)
                self.frozen = False
            self.proc.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        if self.proc and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)

    def record(self) -> dict[str, Any]:
        out = {"role": self.role, "id": self.ident, "pid": self.proc.pid if self.proc else None,
               "exit_code": self.proc.returncode if self.proc else None}
        if self.incarnation or self.injected:
            out.update(incarnation=self.incarnation, fault_killed=self.injected)
        if self.home:
            out["router"] = self.home
        return out

    def records(self) -> list[dict[str, Any]]:
        return [*self.history, self.record()]


@dataclass
class RunOptions:
    scenario: Path = DEFAULT_SCENARIO
    sets: list[str] = field(default_factory=list)
    duration: float | None = None
    seed: int | None = None
    mode: str | None = None
    out: Path | None = None
    router: bool = False
    routers: int = 1  # router topology: 1, or 2 routers connected to each other
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    mavlink: str | None = None
    targets_as_traffic: bool = False  # the MAVLink bridge sends targets as AIS_VESSEL
    foxglove: int | None = None  # port of the live Foxglove bridge
    origin: str | None = None  # --origin LAT,LON[,ALT]: world.origin of the run
    quiet: bool = False
    faults: list[str] = field(default_factory=list)  # --fault inline tables
    auth: bool = True  # router topology: authentication + access control
    credentials: Path | None = None  # user:password file (default: generated per run)


def wait_listening(port: int, child: Child, timeout: float = 30.0) -> bool:
    """Until 127.0.0.1:port accepts a TCP connection (True), or `child` exited, or the timeout
    (False: the caller counts it)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and child.proc is not None and child.proc.poll() is None:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return True
        time.sleep(0.02)  # polling a port that is not open yet: nothing to wait on
    return False


@contextlib.contextmanager
def deferred_interrupts() -> Iterator[Callable[[], bool]]:
    """SIGINT and SIGTERM are noted, not raised, inside the block; yields `again()`, whether
    one came. Outside the main thread (no signal handlers there) it does nothing."""
    seen: list[int] = []
    try:
        old = {sig: signal.signal(sig, lambda s, _f: seen.append(s))
               for sig in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:
        old = {}
    try:
        yield lambda: bool(seen)
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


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
        if opts.origin is not None:  # every process reads it from the run's scenario.toml
            sets.append(f"world.origin={parse_origin(opts.origin).as_list()!r}")
        self.scenario = scenario_mod.load(opts.scenario, sets)
        try:
            origin_of(self.scenario)
        except scenario_mod.ScenarioError as exc:
            raise exc.in_file(str(opts.scenario)) from None
        self.scenario["faults"] += [parse_cli_fault(f) for f in opts.faults]
        try:
            self.faults = faults_from_scenario(self.scenario)
            self.check_topology()
        except scenario_mod.ScenarioError as exc:
            raise exc.in_file(str(opts.scenario)) from None
        self.run_id, self.run_dir = make_run_dir(self.scenario["name"], opts.out)
        self.scenario_file = self.run_dir / "scenario.toml"
        # link faults become network.overrides for the agents' link emulation; the file the
        # processes read keeps only the process faults, so it re-runs to the same schedule
        run_scenario = dict(self.scenario, network=dict(self.scenario["network"]))
        run_scenario["network"]["overrides"] = [*self.scenario["network"]["overrides"],
                                                *link_overrides(self.faults)]
        run_scenario["faults"] = [t for t, f in zip(self.scenario["faults"], self.faults,
                                                    strict=True) if f.kind in LAUNCHER_KINDS]
        links_from_scenario(run_scenario)  # what the agents will build must be valid
        scenario_mod.dump(run_scenario, self.scenario_file)
        # the watcher session's callbacks only hand over; the main loop (`run`) handles them
        self.inbox: queue.SimpleQueue = queue.SimpleQueue()
        self.watcher: ZenohBus | None = None
        self.alive: set[str] = set()
        self.wait_timeouts: dict[str, int] = defaultdict(int)  # bounded waits that timed out
        self.creds: security.FleetCredentials | None = None
        self.children: list[Child] = []
        self.progress_t = 0.0
        self.final = False  # the world's final Clock was seen
        self.lost_bridge: Child | None = None  # the bridge, once it died mid-run
        self.progress_wall = time.monotonic()  # wall time the last Clock arrived
        self.router_ports: dict[str, int] = {}  # router name -> its port on 127.0.0.1
        self.link: LinkRelay | None = None  # two routers: router-2 -> router, cuttable
        self.injector = FaultInjector(self)

    def check_topology(self) -> None:
        """Router faults need the routers: a clear error before anything starts."""
        routers = ROUTERS[:self.opts.routers] if self.opts.router else ()
        for i, f in enumerate(self.faults):
            if f.kind == "kill" and f.process in ROUTERS and f.process not in routers:
                raise scenario_mod.ScenarioError(
                    f"faults[{i}].process", f"no {f.process} in this run (shoal run --router "
                    "starts router, --routers 2 router-2 too)")
            if f.kind == "router_link" and len(routers) < 2:
                raise scenario_mod.ScenarioError(
                    f"faults[{i}].kind", "router_link needs two routers (shoal run --routers 2)")

    # --- topology ---
    def zenoh_args(self, port: int) -> tuple[list[str], list[str]]:
        """(args of the first listening process, args of everyone else)."""
        extra = [a for ep in self.opts.connect for a in ("--connect", ep)]
        extra += [a for ep in self.opts.listen for a in ("--listen", ep)]
        local = f"tcp/127.0.0.1:{port}"
        if self.opts.router:
            return [], ["--zenoh-mode", "client", "--connect", local] + extra
        return ["--listen", local] + extra, ["--connect", local] + extra

    def child(self, role: str, ident: int, args: list[str], user: str | None = None,
              home: str = "") -> Child:
        if self.creds is not None and role != "router":
            args = [*args, *self.creds.user_args(user or (f"{role}-{ident}" if ident
                                                          else role))]
        argv = [sys.executable, "-m", "shoal", *args]
        name = role + (f"-{ident}" if ident else "")
        c = Child(role, ident, argv, self.run_dir / "logs" / f"{name}.log",
                  home=home if self.opts.routers > 1 else "")
        self.children.append(c)
        return c

    def far_agents(self) -> set[int]:
        """Two routers: the second half of the vehicles (by scenario order) are router-2's
        clients; everyone else (world, recorder, supervisor, bridges, the launcher, the first
        half) is the router's."""
        ids = scenario_mod.vehicle_ids(self.scenario)
        return set(ids[(len(ids) + 1) // 2:]) if self.opts.routers > 1 else set()

    def plan_routers(self, port: int) -> dict[str, list[str]]:
        """Add the router(s) to the plan: ports, credentials, one dictionary and access
        control per router (shoal/fleet/security.py). Returns each router's client arguments."""
        extra = [a for ep in self.opts.connect for a in ("--connect", ep)]
        extra += [a for ep in self.opts.listen for a in ("--listen", ep)]
        names = ROUTERS[:self.opts.routers]
        self.router_ports = {"router": port}
        args = {"router": ["router", "--listen", f"tcp/127.0.0.1:{port}"]}
        zids = {name: security.router_zid() for name in names}
        if len(names) > 1:
            self.router_ports["router-2"] = free_port()
            self.link = LinkRelay(port)
            args["router-2"] = ["router", "--listen",
                                f"tcp/127.0.0.1:{self.router_ports['router-2']}",
                                "--connect", f"tcp/127.0.0.1:{self.link.port}"]
        for name in names:
            args[name] += ["--id", zids[name]]
        if self.opts.auth:
            bridges = bool(self.opts.mavlink) or self.opts.foxglove is not None
            users = security.fleet_users(scenario_mod.vehicle_ids(self.scenario), bridges)
            far = [f"agent-{v}" for v in sorted(self.far_agents())]
            near = [u for u in users if u not in far]
            self.creds = security.prepare(self.run_dir, users + list(names[1:]),
                                          self.opts.credentials)
            if len(names) == 1:
                acls = {"router": security.acl_config(self.run_id, users)}
            else:  # each router its own users, and the other router for the users behind it
                security.write_dictionary(self.creds.dictionary_file, self.creds,
                                          near + ["router-2"])
                security.write_dictionary(self.creds.directory / "dictionary-2", self.creds, far)
                acls = security.pair_acls(self.run_id, near, far, zids["router"])
                args["router-2"] += ["--user", "router-2", "--password-file",
                                     str(self.creds.password_file("router-2"))]
            for name in names:
                suffix = "" if name == "router" else "-2"
                security.write_acl(self.run_dir / f"acl{suffix}.json", acls[name])
                args[name] += ["--dictionary-file",
                               str(self.creds.directory / f"dictionary{suffix}"),
                               "--acl-file", str(self.run_dir / f"acl{suffix}.json")]
        for name in names:
            self.child("router", 0 if name == "router" else 2, args[name])
        return {name: ["--zenoh-mode", "client", "--connect",
                       f"tcp/127.0.0.1:{self.router_ports[name]}", *extra] for name in names}

    def plan(self) -> None:
        port = self.port = free_port()
        first, rest = self.zenoh_args(port)
        far_rest = rest
        common = ["--run", self.run_id, "--scenario", str(self.scenario_file),
                  "--run-dir", str(self.run_dir)]
        if self.opts.router:
            clients = self.plan_routers(port)
            first = rest = clients["router"]
            far_rest = clients.get("router-2", rest)
        waits = ["--wait-for", "recorder/0", "--wait-for", "supervisor/0"]
        if self.opts.mavlink:
            waits += ["--wait-for", "bridge/mavlink"]
        if self.opts.foxglove is not None:
            waits += ["--wait-for", "bridge/foxglove"]
        self.child("world", 0, ["world", *common, *first, *waits], home="router")
        self.child("recorder", 0, ["recorder", *common, *rest], home="router")
        self.child("supervisor", 0, ["supervisor", *common, *rest], home="router")
        far = self.far_agents()
        for vid in scenario_mod.vehicle_ids(self.scenario):
            self.child("agent", vid, ["agent", "--id", str(vid), *common,
                                      *(far_rest if vid in far else rest)],
                       home="router-2" if vid in far else "router")
        if self.opts.mavlink:
            from shoal.commands.bridge import bridge_argv

            traffic = ["--targets-as-traffic"] if self.opts.targets_as_traffic else []
            self.child("bridge", 0, [*bridge_argv(self.opts.mavlink), *traffic, *common, *rest],
                       home="router")
        if self.opts.foxglove is not None:
            from shoal.commands.bridge import foxglove_argv

            # its own user: control and events, token alive/bridge/foxglove (fleet/security.py)
            self.child("foxglove", 0, [*foxglove_argv(self.opts.foxglove), *common, *rest],
                       home="router")
        self.watch_opts = ZenohOptions(
            mode="client" if self.opts.router else "peer",
            connect=[f"tcp/127.0.0.1:{port}", *self.opts.connect],
            user="launcher" if self.creds else None,
            password=self.creds.passwords["launcher"] if self.creds else None,
            # the router is a child that may take long to boot on a loaded machine
            extra={"connect/timeout_ms": 60000} if self.opts.router else {})

    # --- running ---
    def by_role(self, role: str) -> list[Child]:
        return [c for c in self.children if c.role == role]

    def on_clock(self, key: str, payload: bytes) -> None:
        """A Clock arrived (main loop): progress, then the faults due by its sim time."""
        try:
            msg = decode(payload, Clock)
        except DecodeError:
            return
        self.progress_t = msg.t
        self.progress_wall = time.monotonic()
        self.injector.on_clock(msg.t, msg.paused, msg.final, self.watcher)
        if msg.final:
            self.final = True

    def on_alive(self, key: str, up: bool) -> None:
        (self.alive.add if up else self.alive.discard)(key)

    def pump(self, timeout: float) -> None:
        """Handle what the watcher's callbacks handed over, waiting at most `timeout` s for
        the first item."""
        try:
            item = take(self.inbox, timeout)
        except queue.Empty:
            return
        while True:
            kind, key, value = item
            (self.on_clock if kind == "clock" else self.on_alive)(key, value)
            try:
                item = self.inbox.get_nowait()
            except queue.Empty:
                return

    def write_processes(self) -> None:
        (self.run_dir / "processes.json").write_text(json.dumps(
            [c.record() for c in self.children], indent=1))

    def write_stats(self) -> None:
        """RUN_DIR/stats/launcher.json: the launcher's own bounded waits that timed out."""
        (self.run_dir / "stats").mkdir(parents=True, exist_ok=True)
        (self.run_dir / "stats" / "launcher.json").write_text(json.dumps(
            {"role": "launcher", "id": 0, "cpu_s": time.process_time(),
             "wait_timeouts": dict(self.wait_timeouts)}, indent=1))

    def show_progress(self, wall0: float, last: list[float]) -> None:
        """A progress line on stderr (stdout keeps the results): sim time, percent, speed and
        the wall time left at the speed so far; redrawn on a terminal, every 10 % otherwise."""
        if self.opts.quiet:
            return
        dur = self.scenario["run"]["duration"]
        wall = time.monotonic() - wall0
        ratio = self.progress_t / wall if wall > 0 else 0.0
        pct = 100.0 * self.progress_t / dur if dur > 0 else 100.0
        eta = f"{(dur - self.progress_t) / ratio:6.0f} s left" if ratio > 0 else "     ? s left"
        line = (f"sim {self.progress_t:8.1f} / {dur:g} s {pct:5.1f} %   x{ratio:6.1f} real time"
                f"   {eta}")
        if sys.stderr.isatty():
            print("\r" + line, end="", file=sys.stderr, flush=True)
        elif self.progress_t >= last[0] + 0.1 * dur:
            last[0] = self.progress_t
            print(line, file=sys.stderr, flush=True)

    def bridge_lost(self, c: Child) -> None:
        """Warn once: telemetry to the ground station stopped, the run goes on without it."""
        if self.lost_bridge is None:
            self.lost_bridge = c
            print(f"shoal run: warning: {c.name} (pid {c.proc.pid}) exited with code "
                  f"{c.proc.returncode} at sim t = {self.progress_t:.1f} s; the fleet goes on "
                  f"without {'Foxglove' if c.role == 'foxglove' else 'ground-station'} telemetry "
                  f"(log: {c.log})", file=sys.stderr, flush=True)

    def failed_child(self, world_done: bool) -> Child | None:
        for c in self.children:
            code = c.proc.poll() if c.proc else None
            if code is None or c.stopped_by_us or c.injected:
                continue
            if c.role in BRIDGES and self.progress_t > 0:
                self.bridge_lost(c)  # a dead bridge never stalls the fleet
                continue
            if code != 0:
                return c
            if c.role in ("recorder", "supervisor", "router", *BRIDGES, "world"):
                if c.role != "world":
                    return c  # exited 0 on its own before the end: still a failure
            elif c.role == "agent" and not (world_done or self.final) \
                    and not self.run_ending():
                return c
        return None

    def run_ending(self) -> bool:
        """An agent exited 0: it saw the world's final Clock, which reaches the launcher as
        the final progress Clock a moment later (another message, maybe another route). Wait
        for that or for the world's exit, at most FINAL_GRACE_S (counted if it times out)."""
        world = self.by_role("world")[0]
        deadline = time.monotonic() + FINAL_GRACE_S
        while not self.final and world.proc.poll() is None:
            left = deadline - time.monotonic()
            if left <= 0:
                self.wait_timeouts["final"] += 1
                return False
            self.pump(min(left, 0.05))
        return True

    def run(self) -> int:
        deferred = contextlib.ExitStack()  # signals held from the stop until the summary
        try:
            return self._run(deferred)
        finally:
            deferred.close()

    def _run(self, deferred: contextlib.ExitStack) -> int:
        self.plan()
        wall0 = time.monotonic()
        watcher = None
        interrupted = False
        failure: Child | None = None
        try:
            for c in self.children:
                c.start()
            self.write_processes()
            # open the launcher's own session once the first process listens: a session whose
            # first connect is refused was seen to miss the clock for the whole run
            first = self.by_role("router")[0] if self.opts.router else self.by_role("world")[0]
            if not wait_listening(self.port, first) and first.proc.poll() is None:
                self.wait_timeouts["listening"] += 1
                print(f"shoal run: warning: {first.name} did not listen on port {self.port} "
                      "within 30 s; going on", file=sys.stderr, flush=True)
            (self.run_dir / "run.json").write_text(json.dumps(  # for tools: once listening
                {"run_id": self.run_id, "endpoint": f"tcp/127.0.0.1:{self.port}",
                 "mode": "client" if self.opts.router else "peer",
                 "auth": self.creds is not None}, indent=1))
            watcher = ZenohBus(self.watch_opts)
            put = self.inbox.put
            watcher.watch_alive(Keys(self.run_id).alive_all,
                                lambda key, up: put(("alive", key, up)))
            self.watcher = watcher
            # process faults are timed in sim time: every tick's Clock; else the world's
            # progress Clock (a few per wall second) is enough for the progress line
            keys = Keys(self.run_id)
            watcher.subscribe(keys.clock if self.injector.schedule.actions else keys.progress,
                              lambda key, payload: put(("clock", key, payload)))
            world = self.by_role("world")[0]
            last = [-1e9]
            while world.proc.poll() is None:
                failure = self.failed_child(False) or self.injector.service_faults(watcher)
                if failure:
                    break
                self.injector.service_router(watcher)
                self.show_progress(wall0, last)
                self.pump(0.2)
            if failure is None and world.proc.returncode not in (0, None):
                failure = world
            if failure is None:
                self.wait_agents()
                failure = self.failed_child(True)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            # a second Ctrl-C/SIGTERM must cut short neither the cleanup (orphans) nor the
            # results: from here until the summary is written it is only noted
            again = deferred.enter_context(deferred_interrupts())
            if not self.opts.quiet and sys.stderr.isatty():
                print(file=sys.stderr)
            self.stop_all(failure is not None or interrupted)
            if watcher is not None:
                self.watcher = None
                watcher.close()
            if self.link is not None:
                self.link.close()
        wall = time.monotonic() - wall0
        self.injector.write_log()
        self.write_stats()
        if any(c.role == "recorder" and (c.incarnation or c.injected) for c in self.children):
            from shoal.recorder.recover import recover

            recover(self.run_dir)
        records = [r for c in self.children for r in c.records()]
        data = RunData.load(self.run_dir, self.scenario, records, wall)
        self.summary = write_summary(data)
        deferred.close()
        interrupted |= again()
        if interrupted:
            print(f"shoal run: interrupted; partial results in {self.run_dir}", file=sys.stderr)
            return 130
        if failure is not None:
            code = failure.proc.returncode
            hint = ""
            inj = self.injector
            outage = inj.outage or (inj.outages[-1] if inj.outages else None)
            if outage is not None and failure.role == "agent" and code == 0:
                hint = (f" after the {outage['kind'].replace('_', ' ')} of {outage['process']} "
                        f"at t = {outage['t']:g} s: an agent stops {AGENT_WORLD_GRACE_S:g} s "
                        "after losing the world's token while it has a router "
                        "(docs/deployment.md)")
            raise RunFailed(f"{failure.name} (pid {failure.proc.pid}) exited with code {code}"
                            f"{hint}: {failure.last_error() or 'no output'} (log: {failure.log}); "
                            f"results so far in {self.run_dir}")
        bad = [c for c in self.children if c.proc.returncode not in (0,) and not c.injected
               and c is not self.lost_bridge]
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
                self.wait_timeouts["agents_exit"] += 1  # stopped by stop_all, and counted

    def stop_all(self, abort: bool) -> None:
        """World first (it ends the clock), then agents, supervisor, bridge, recorder, router."""
        order = ["world", "agent", "supervisor", *BRIDGES, "recorder", "router"]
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
