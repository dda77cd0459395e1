"""Fault injection of `shoal run` (docs/faults.md): the launcher's state machine that executes
the schedule of `[[faults]]` / `--fault` at sim time (shoal/fleet/faults.py plans it), restarts
killed processes and waits for them to come up, and carries a router outage through its phases
(docs/deployment.md, "Losing a router"), writing RUN_DIR/faults.json.

It acts on the launcher's children and reads what the launcher's watcher saw (`fleet`: the
liveliness tokens, the last Clock's sim time); the clock is paused and resumed through
FleetControl on the watcher's session.
"""

from __future__ import annotations

import json
import signal
import socket
import time
from typing import TYPE_CHECKING, Any

from proto import FleetControl, Keys, encode
from shoal.fleet.faults import Action, Schedule
from shoal.runtime.transport import ZenohBus

if TYPE_CHECKING:
    from shoal.fleet.launcher import Child, Launcher

RESTART_UP_TIMEOUT_S = 15.0  # wall s the clock waits for a restarted process's token
RESTART_UP_RETRIES = 2  # a restarted process not up by then is killed and started again
ROUTER_PAUSE_TIMEOUT_S = 5.0  # lockstep: wall s to see the clock held before a router is killed


class FaultInjector:
    def __init__(self, fleet: Launcher) -> None:
        self.fleet = fleet
        self.schedule = Schedule(fleet.faults, fleet.scenario)
        self.log: list[dict[str, Any]] = []
        self.waiting_up: dict[str, tuple[Child, float]] = {}  # alive key -> (child, deadline)
        self.up_tries: dict[str, int] = {}  # alive key -> restarts of a process never up
        self.paused_by_us = False
        self.outage: dict[str, Any] | None = None  # the router outage under way
        self.outages: list[dict[str, Any]] = []  # router kills and link cuts, when over
        self.clock_held = 0  # paused Clocks seen since our last pause

    def on_clock(self, t: float, paused: bool, final: bool, watcher: ZenohBus | None) -> None:
        """A Clock reached the launcher: count a held clock, execute what is due."""
        self.clock_held += paused
        due = self.schedule.due(t) if not final else []
        if due and watcher is not None:
            for action in due:
                self.execute(action, watcher)

    def run_lockstep(self) -> bool:
        return self.fleet.scenario["run"]["mode"] == "lockstep"

    def find(self, process: str) -> Child | None:
        return next((c for c in self.fleet.children if c.name == process), None)

    def execute(self, action: Action, watcher: ZenohBus) -> None:
        c = self.find(action.process)
        entry = {"t": round(self.fleet.progress_t, 3), "at": action.t, "action": action.what,
                 "process": action.process}
        if c is None or c.proc is None:
            entry["skipped"] = "no such process in this run"
        elif action.what in ("kill", "cut", "mend") and c.role == "router":
            if self.router_fault(action, c, watcher, entry):
                return
        elif action.what == "kill":
            entry["pid"] = c.proc.pid
            c.injected = True
            c.signal_group(signal.SIGKILL)
            c.proc.wait()
            # its token may outlive it here for a moment: a restart must wait for the new one
            self.fleet.alive.discard(Keys(self.fleet.run_id).alive(c.role, c.ident))
        elif action.what == "restart":
            if self.run_lockstep():
                self.control(watcher, "pause")  # sim time waits while the process boots
            c.restart()
            entry.update(pid=c.proc.pid, incarnation=c.incarnation)
            self.fleet.write_processes()
            key = Keys(self.fleet.run_id).alive(c.role, c.ident)
            self.fleet.alive.discard(key)  # the old token, routed through another peer, came late
            self.waiting_up[key] = (c, time.monotonic() + RESTART_UP_TIMEOUT_S)
            self.up_tries[key] = 0
        elif action.what in ("stop", "cont"):
            entry["pid"] = c.proc.pid
            c.signal_group(signal.SIGSTOP if action.what == "stop" else signal.SIGCONT)
            c.frozen = action.what == "stop"
        self.log.append(entry)

    def sim_now(self) -> float:
        """Sim time now as the launcher knows it: the last Clock's, plus (realtime) the wall
        time since, which is the world's schedule while no Clock reaches the launcher."""
        if self.run_lockstep():
            return self.fleet.progress_t
        return self.fleet.progress_t + time.monotonic() - self.fleet.progress_wall

    def router_fault(self, action: Action, c: Child, watcher: ZenohBus,
                     entry: dict[str, Any]) -> bool:
        """Start a router kill or a link cut (`mend` ends a cut). Returns True if the fault
        log entry is written later (a kill in lockstep waits for the clock to hold)."""
        if action.what == "mend":
            self.fleet.link.mend()
            if self.outage is not None and self.outage["kind"] == "router_link":
                self.outage.update(phase="rejoining", deadline=time.monotonic()
                                   + RESTART_UP_TIMEOUT_S)
            return False
        if self.outage is not None:
            entry["skipped"] = "another router outage is under way"
            return False
        self.outage = {"kind": "router_kill" if action.what == "kill" else "router_link",
                       "process": c.name, "at": action.t, "t": round(self.fleet.progress_t, 3),
                       "expect": set(self.fleet.alive), "entry": entry, "child": c,
                       "delay": action.delay}
        if action.what == "cut":
            self.fleet.link.cut()
            self.outage.update(phase="down", wall=time.monotonic())
            return False
        if self.run_lockstep():  # sim time holds while the router is down
            self.clock_held = 0
            self.control(watcher, "pause")
            self.outage.update(phase="pausing",
                               deadline=time.monotonic() + ROUTER_PAUSE_TIMEOUT_S)
            return True
        self.kill_router()
        return True

    def kill_router(self) -> None:
        """SIGKILL the router and start its next incarnation at once, which opens its session
        `delay` wall s later (`--open-at`): the outage is the delay, not the delay plus the
        interpreter's start-up (1.6 s on a loaded 2-core machine)."""
        o = self.outage
        c: Child = o["child"]
        o["entry"].update(t=round(self.fleet.progress_t, 3), pid=c.proc.pid)
        c.injected = True
        c.signal_group(signal.SIGKILL)
        c.proc.wait()
        o.update(phase="down", wall=time.monotonic(), t=round(self.fleet.progress_t, 3))
        self.log.append(o["entry"])
        c.restart(["--open-at", f"{time.time() + o['delay']:.3f}"])
        self.fleet.write_processes()
        o["deadline"] = o["wall"] + o["delay"] + RESTART_UP_TIMEOUT_S

    def service_router(self, watcher: ZenohBus) -> None:
        """Carry a router outage through its phases: pausing (lockstep: the clock must hold
        first, two paused Clocks, at most ROUTER_PAUSE_TIMEOUT_S, counted `router_pause`),
        down (until the new router listens, or the cut is mended), rejoining (until every
        liveliness token seen before the fault is back, at most RESTART_UP_TIMEOUT_S, else
        `up_timeout`, counted), then the clock resumes and the outage is reported."""
        o = self.outage
        if o is None:
            return
        now = time.monotonic()
        if o["phase"] == "pausing":
            # the world's second paused Clock: what it put before holding (the last tick's
            # TickRecord goes out after the first) has passed the router
            if self.clock_held >= 2 or now > o["deadline"]:
                if self.clock_held < 2:
                    self.fleet.wait_timeouts["router_pause"] += 1
                self.kill_router()
            return
        c: Child = o["child"]
        if o["phase"] == "down" and o["kind"] == "router_kill":
            if c.proc.poll() is not None:
                return  # died on its own: failed_child reports it
            with socket.socket() as sock:
                if sock.connect_ex(("127.0.0.1", self.fleet.router_ports[c.name])) != 0:
                    if now > o["deadline"]:
                        self.fleet.wait_timeouts["router_listening"] += 1
                        o["phase"] = "rejoining"
                    return
            o.update(phase="rejoining", listening_s=round(now - o["wall"], 3),
                     deadline=now + RESTART_UP_TIMEOUT_S)
            self.log.append({"t": round(self.sim_now(), 3), "action": "restart",
                                   "process": c.name, "incarnation": c.incarnation,
                                   "pid": c.proc.pid})
        if o["phase"] != "rejoining":
            return
        missing = o["expect"] - self.fleet.alive
        if missing and now <= o["deadline"]:
            return
        self.log.append({"t": round(self.sim_now(), 3),
                               "action": "up_timeout" if missing else "up",
                               "process": c.name, "incarnation": c.incarnation})
        row = {k: o[k] for k in ("kind", "process", "at", "t")}
        row.update(t_back=round(self.sim_now(), 3), wall_s=round(now - o["wall"], 3),
                   missing=sorted(missing))
        if "listening_s" in o:
            row["listening_s"] = o["listening_s"]
        self.outages.append(row)
        self.outage = None
        if self.paused_by_us and not self.waiting_up:
            self.control(watcher, "resume")

    def control(self, watcher: ZenohBus, action: str) -> None:
        watcher.publish(Keys(self.fleet.run_id).control, encode(FleetControl(action=action,
                                                                       source="launcher")))
        self.paused_by_us = action == "pause"

    def service_faults(self, watcher: ZenohBus) -> Child | None:
        """Resume the clock once every restarted process is alive again. One whose token was
        not seen within RESTART_UP_TIMEOUT_S is started again (`up_retry`, at most
        RESTART_UP_RETRIES times), then the clock resumes anyway (`up_timeout`).
        Returns a restarted child that died before coming up."""
        now = time.monotonic()
        for key, (c, deadline) in list(self.waiting_up.items()):
            if key in self.fleet.alive:
                del self.waiting_up[key]
                self.log.append({"t": round(self.fleet.progress_t, 3), "action": "up",
                                       "process": c.name, "incarnation": c.incarnation})
            elif c.proc.poll() is not None:
                return c
            elif now > deadline and self.up_tries.get(key, 0) < RESTART_UP_RETRIES:
                # never joined the fleet (seen: a restarted peer that received nothing for
                # 20 s): start it once more, as a new incarnation
                self.up_tries[key] = self.up_tries.get(key, 0) + 1
                c.injected = True  # killed by the launcher on purpose (record: fault_killed)
                c.signal_group(signal.SIGKILL)
                c.proc.wait()
                c.restart()
                self.fleet.write_processes()
                self.waiting_up[key] = (c, time.monotonic() + RESTART_UP_TIMEOUT_S)
                self.log.append({"t": round(self.fleet.progress_t, 3), "action": "up_retry",
                                       "process": c.name, "incarnation": c.incarnation,
                                       "pid": c.proc.pid})
            elif now > deadline:
                del self.waiting_up[key]
                self.log.append({"t": round(self.fleet.progress_t, 3), "action": "up_timeout",
                                       "process": c.name, "incarnation": c.incarnation})
        if self.paused_by_us and not self.waiting_up and self.outage is None:
            self.control(watcher, "resume")
        return None

    def write_log(self) -> None:
        if self.outage is not None and "wall" in self.outage:  # still under way at the end
            o = self.outage
            self.outages.append({**{k: o[k] for k in ("kind", "process", "at", "t")},
                                 "t_back": None, "wall_s": None,
                                 "missing": sorted(o["expect"] - self.fleet.alive)})
            self.outage = None
        (self.fleet.run_dir / "faults.json").write_text(json.dumps(
            {"planned": [f.as_dict() for f in self.fleet.faults], "log": self.log,
             "outages": self.outages}, indent=1))
