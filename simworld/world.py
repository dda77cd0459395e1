"""The world process: integrates the true state of the fleet, owns the clock.

Lockstep (default): publish the Clock of tick k (every vehicle's measured state, the target
reports due, the detections), wait until every live agent has published its Command for tick k
(at most run.lockstep_timeout wall seconds), apply the failsafe to the silent ones, integrate
one control period with RK4 at the physics rate, repeat. Realtime: publish tick k at wall time
k dt, take the Commands that arrive by (k + 1) dt, hold the older one of a vehicle that missed;
once every live vehicle has answered, integrate at once (the next state is then ready and
goes out at (k + 1) dt, not a period's integration later).

After each tick's commands are in (lockstep; realtime: all of them, else at the deadline) the
world closes one TickRecord: the tick's Clock and every Command it received since the last
record, as the original bytes, so the recorder and the supervisor get one message per tick,
not one per vehicle. The record is put and the substeps are handed to the exact safety check
(a child process, `simworld.check_worker`) right after the next Clock went out
(`bookkeeping`), while the agents compute (lockstep), or once the tick's commands are in
(realtime); the tick does not wait for the check. A progress Clock (no measurements) goes
to the launcher at most every PROGRESS_S.

The true state and its integration live in `simworld.state.TrueState`; the failsafe (hold a
silent vehicle's last command for world.failsafe_hold_s of sim time, then stop; every start is
reported as an Event) in `simworld.failsafe.Failsafe`; deadlines in `simworld.deadline`.

FleetControl "pause" holds the loop before the next tick: the Clock of the last tick is
re-published with paused=True every PAUSED_CLOCK_S of wall time; "resume" continues (realtime
mode shifts its wall schedule by the time held, so sim time does not jump).

A vehicle that let one lockstep wait time out (frozen, hung) is not waited for again until it
answers (any Command from it, even a late one), so one silent process costs the fleet one
timeout, not one per tick. A vehicle whose agent's liveliness token comes back after vanishing
(a restart) is timed until its first applied command: stats `rejoins` (docs/faults.md).

Every deadline is accounted per vehicle (`simworld.deadline`, summary `deadline`): commands
that missed their tick, their response time and the age of the command applied. The handlers
(`on_*`) run on the process's main loop (`Node.run_until`), between the loop's own steps.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from proto import (
    Clock,
    Command,
    Event,
    FleetControl,
    Obstacles,
    TargetState,
    TickRecord,
    VehicleState,
)
from proto.keys import vehicle_id_of
from shoal.runtime.node import VEHICLE_CAP, Node
from simworld.deadline import DeadlineStats
from simworld.failsafe import Failsafe
from simworld.perception import detect_from_scenario, obstacle_poses, obstacles_from_scenario
from simworld.state import MinSeparation, TrueState

STARTUP_TIMEOUT_S = 60.0
PAUSED_CLOCK_S = 0.5  # wall period of the paused=True Clock while the fleet is paused
CONTROL_ACTIONS = ("pause", "resume", "stop")
# the wait at the end for the exact check of the substeps it has not reached yet; it trails the
# fleet by `check_lag_max_s` (0.1-8 s measured on the road scenarios, docs/performance.md)
CHECK_FINISH_S = 60.0
PROGRESS_S = 0.2  # wall period of the progress Clock for the launcher (a progress line)


class World:
    def __init__(self, node: Node, wait_for: list[str]) -> None:
        self.node, sc = node, node.scenario
        self.run, w = sc["run"], sc["world"]
        self.state = TrueState(sc)
        self.ids, self.n = self.state.ids, self.state.n
        self.index = {vid: i for i, vid in enumerate(self.ids)}
        self.report_period = [1.0 / float(t.get("report_rate", 1.0)) for t in sc["targets"]]
        self.dt = 1.0 / self.run["control_rate"]
        self.substeps = int(round(self.run["physics_rate"] / self.run["control_rate"]))
        self.ticks = int(round(self.run["duration"] * self.run["control_rate"]))
        self.failsafe = Failsafe(self.ids, w["failsafe_hold_s"])
        self.obstacles = obstacles_from_scenario(sc)
        self.sensor_range = float(sc["safety"]["sensor_range"])
        self.check_worker = None  # the exact safety check, in a child process
        if sc["safety"]["exact_check"]:
            from simworld.check_worker import CheckWorker

            self.check_worker = CheckWorker(sc, idle=self.run["mode"] == "realtime")
        self.separation = MinSeparation(self.n)  # closest true distance of any two vehicles
        self.wait_for = wait_for
        self.alive: set[str] = set()
        self.tick = -1
        self.cmds: dict[int, Command] = {}
        self.tick_wall = 0.0  # wall time state `tick` went out
        self.tick_deadline = float("inf")  # realtime: wall time by which its commands count
        self.deadline = DeadlineStats(self.ids, self.ticks, self.dt)
        self.paused = False
        self.log = node.series_log()
        self.clock_t = 0.0  # sim time of the last Clock put
        # the tick's TickRecord: its Clock and every Command received since the last record
        self.record_keys: list[str] = []
        self.record_payloads: list[bytes] = []
        self.next_progress = 0.0  # wall time of the next progress Clock
        self.record_ready: TickRecord | None = None  # closed, put after the next Clock
        self.to_check: list[tuple[float, np.ndarray]] = []  # (t, true poses) per substep
        self.integrated_at = 0.0  # wall time of the last integration (the substeps' age)

    # --- handlers (on the main loop): decode already done by Node ---
    def on_cmd(self, key: str, msg: Command) -> None:
        if msg.id != vehicle_id_of(key):  # not the key's vehicle: refused, not recorded
            self.node.counters.reject(key, "foreign")
            return
        self.record_keys.append(key)  # recorded whether applied or not (late)
        self.record_payloads.append(self.node.payload)
        i = self.index.get(msg.id)
        if i is None:
            return
        self.failsafe.answered(msg.id)
        arrived = self.node.received_at  # on the Zenoh thread, not when handled here
        if msg.tick != self.tick or arrived > self.tick_deadline:
            self.deadline.late_arrivals += 1
            return
        self.cmds[msg.id] = msg
        self.deadline.answered(msg.tick, i, arrived - self.tick_wall)

    def on_alive(self, key: str, up: bool) -> None:
        role_id = "/".join(key.split("/")[-2:])
        (self.alive.add if up else self.alive.discard)(role_id)
        role, _, ident = role_id.partition("/")
        if role == "agent" and ident.isdigit() and int(ident) in self.index:
            self.failsafe.agent_alive(int(ident), up, max(self.tick, 0) * self.dt)

    def on_control(self, key: str, msg: FleetControl) -> None:
        if msg.action not in CONTROL_ACTIONS:
            self.node.counters.reject(key, "unknown_action")  # no Event: a flood stays quiet
            return
        if msg.action == "pause":
            self.paused = True
        elif msg.action == "resume":
            self.paused = False
        elif msg.action == "stop":
            self.node.stop.set()
        self.event("info", f"fleet {msg.action} requested by {msg.source or 'unknown'}")

    def _live_agents(self) -> set[int]:
        return {vid for vid in self.ids
                if f"agent/{vid}" in self.alive and vid not in self.failsafe.unresponsive}

    def _all_in(self) -> bool:
        return self._live_agents() <= set(self.cmds)

    # --- helpers ---
    def event(self, level: str, text: str) -> None:
        self.node.publish(self.node.keys.events,
                          Event(t=self.clock_t, level=level, source="world", text=text))

    def wait_startup(self) -> bool:
        need = {f"agent/{vid}" for vid in self.ids} | set(self.wait_for)
        if not self.node.run_until(lambda: need <= self.alive, STARTUP_TIMEOUT_S):
            missing = ", ".join(sorted(need - self.alive))
            print(f"world: processes never came up: {missing}", flush=True)
            return False
        return True

    def publish_tick(self, k: int, t: float) -> None:
        """One Clock for tick k with every vehicle's measured state, the target reports due
        and each vehicle's detections (one put: the measurements cannot overtake each other)."""
        x = self.state.x
        targets = [TargetState(id=tid, t=t, pose=x[self.n + j, :3].tolist(), seq=k)
                   for j, (tid, period) in enumerate(zip(self.state.target_ids, self.report_period,
                                                         strict=True))
                   if k % max(1, int(round(period / self.dt))) == 0]
        detections = []
        if self.obstacles:
            seen = detect_from_scenario(self.obstacles, x[:self.n, :3], t, self.sensor_range)
            for vid, det in zip(self.ids, seen, strict=True):
                if det:
                    corners = [c.tolist() for oid in sorted(det) for c in det[oid]]
                    detections.append(Obstacles(t=t, ids=sorted(det), corners=corners,
                                                observer=vid))
        states = []
        for i, vid in enumerate(self.ids):
            pose, vel = self.state.measured(i)
            states.append(VehicleState(id=vid, tick=k, t=t, pose=pose, vel=vel))
        self.tick_wall = time.monotonic()
        self.publish_clock(Clock(tick=k, t=t, dt=self.dt, paused=self.paused, states=states,
                                 targets=targets, detections=detections))

    def publish_clock(self, clock: Clock) -> None:
        """Put a Clock, keep it for the tick's record, and tell the launcher the progress
        (at most every PROGRESS_S wall, and the final one)."""
        keys = self.node.keys
        self.clock_t = clock.t  # events carry the sim time of the last Clock (also paused)
        self.record_keys.append(keys.clock)
        self.record_payloads.append(self.node.publish(keys.clock, clock))
        now = time.monotonic()
        if now >= self.next_progress or clock.final:
            self.next_progress = now + PROGRESS_S
            self.node.publish(keys.progress, Clock(tick=clock.tick, t=clock.t, dt=clock.dt,
                                                   paused=clock.paused, final=clock.final))

    def close_record(self, k: int, t: float) -> None:
        """The TickRecord of what went out and came in since the last one, put by the next
        `bookkeeping` (after the next Clock)."""
        if self.record_keys:
            if self.record_ready is not None:
                self.node.publish(self.node.keys.record, self.record_ready)
            self.record_ready = TickRecord(tick=k, t=t, keys=self.record_keys,
                                           payloads=self.record_payloads)
            self.record_keys, self.record_payloads = [], []

    def step_world(self, k: int, t: float) -> None:
        """Close tick k: its record, its commands (failsafe for the missing), one period."""
        self.close_record(k, t)
        self.apply_commands(t)
        self.tick = -1
        self.integrate(t)

    def apply_commands(self, t: float) -> None:
        self.deadline.applied(self.tick, np.array([vid in self.cmds for vid in self.ids]))
        for vid in self.failsafe.apply(self.cmds, self.state.u, t):
            self.event("warning", f"vehicle {vid}: no command for tick {self.tick}; "
                       f"failsafe (hold {self.failsafe.hold_s:g} s, then stop)")
        self.state.steer_targets()

    def integrate(self, t: float) -> None:
        """One control period; each substep's true poses wait in `self.to_check` for the
        safety check, which runs once the next Clock is out."""
        self.to_check += self.state.integrate(t, self.dt, self.substeps)
        self.integrated_at = time.monotonic()

    def bookkeeping(self) -> None:
        """What the next tick does not wait for, done while the agents compute it: the
        previous tick's TickRecord and the safety check of its substeps."""
        if self.record_ready is not None:
            self.node.publish(self.node.keys.record, self.record_ready)
            self.record_ready = None
        if self.to_check:
            self.check_safety(self.to_check)
            self.to_check = []

    def check_safety(self, substeps: list[tuple[float, np.ndarray]]) -> None:
        """The closest vehicle distance, and the tick's substeps to the exact check."""
        for _, poses in substeps:
            self.separation.update(poses[:, :2])
        if self.check_worker is not None:
            self.check_worker.check([(t, poses, obstacle_poses(self.obstacles, t),
                                      self.integrated_at) for t, poses in substeps])

    def safety_summary(self) -> dict[str, Any] | None:
        """The exact check's summary (docs/safety.md "World safety check") with
        `check_lag_max_s`; None when the check is off or its process did not finish within
        CHECK_FINISH_S (counted as the wait timeout `safety_check`)."""
        if self.check_worker is None:
            return None
        out = self.check_worker.summary(CHECK_FINISH_S)
        if out is None:
            self.node.wait_timeouts["safety_check"] += 1
        return out

    # --- main loop ---
    def run_loop(self) -> None:
        realtime = self.run["mode"] == "realtime"
        timeout = self.run["lockstep_timeout"]
        run_until = self.node.run_until
        stop = self.node.stop
        wall0 = self.wall0 = time.monotonic()
        k = 0
        for k in range(self.ticks + 1):
            t = k * self.dt
            wall0 += self.hold(k)
            self.tick = k
            self.cmds = {}
            if stop.is_set():
                break
            if realtime and time.monotonic() - (wall0 + k * self.dt) > self.dt:
                self.deadline.overruns += 1  # the world itself is a period behind the wall
            self.publish_tick(k, t)
            self.log.append(t=t, pose=self.state.x[:, :3].ravel().copy(),
                            vel=self.state.x[:, 3:5].ravel().copy())
            if not realtime:  # lockstep: while the agents compute (nothing else to wait for)
                self.bookkeeping()
            if k == self.ticks and realtime:
                break
            integrated = False
            if realtime:  # take the commands that arrive by the tick's wall deadline, also
                # those still queued when the world itself is behind (they were in time);
                # the bookkeeping waits until they are in: the agents' steps come first
                self.tick_deadline = wall0 + (k + 1) * self.dt
                early = run_until(self._all_in,
                                  max(0.0, self.tick_deadline - time.monotonic()))
                self.bookkeeping()
                if early and not stop.is_set():  # every live vehicle answered: the next
                    # state now, so that it goes out on schedule, not a step's work later
                    self.step_world(k, t)
                    integrated = True
                run_until(lambda: False, max(0.0, self.tick_deadline - time.monotonic()))
                self.node.drain()
            elif not run_until(self._all_in, timeout) and not stop.is_set():
                self.deadline.lockstep_timeouts += 1
                self.node.wait_timeouts["commands"] += 1
                self.failsafe.unresponsive |= self._live_agents() - set(self.cmds)
            if not realtime:  # what is queued: with no live agent `_all_in` holds at once and
                # the loop took nothing, so a restart's pause, its new token and its first
                # Commands waited forever (a one-vehicle fleet then ran on without control)
                self.node.drain()
            if integrated:
                if stop.is_set():
                    break
                continue
            if k == self.ticks or stop.is_set():  # the last tick is answered (and
                self.close_record(k, t)  # logged) too, not integrated; a stop request is
                break  # not a silent vehicle
            self.step_world(k, t)
        self.loop_wall_s = time.monotonic() - wall0
        t_end = min(k, self.ticks) * self.dt
        self.publish_clock(Clock(tick=max(self.tick, 0), t=t_end, dt=self.dt, final=True))
        self.close_record(max(self.tick, 0), t_end)
        self.bookkeeping()

    def hold(self, k: int) -> float:
        """While paused: re-publish the last Clock with paused=True every PAUSED_CLOCK_S (wall),
        so the ground station and the recording show the clock holding. Returns the wall time
        held, which realtime mode adds to its schedule (no catch-up burst after a resume);
        0 when not paused (the call's own microseconds would otherwise shift the schedule)."""
        if not self.paused:
            return 0.0
        held0 = time.monotonic()
        last = max(k - 1, 0)
        while self.paused and not self.node.stop.is_set():
            self.publish_clock(Clock(tick=last, t=last * self.dt, dt=self.dt, paused=True))
            self.close_record(last, last * self.dt)
            self.bookkeeping()
            self.node.run_until(lambda: not self.paused, PAUSED_CLOCK_S)
        return time.monotonic() - held0

    def outputs(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        series = self.log.arrays()
        extra = {
            "vehicle_ids": self.ids, "target_ids": self.state.target_ids,
            "sim_time_s": float(series["t"][-1]) if len(series.get("t", [])) else 0.0,
            "min_separation_m": self.separation.value(),
            "failsafe_events": self.failsafe.events,
            "failsafe_ticks": dict(zip(map(str, self.ids), self.failsafe.ticks.tolist(),
                                       strict=True)),
            "late_commands": self.deadline.late_arrivals,
            "lockstep_timeouts": self.deadline.lockstep_timeouts,
            "deadline": self.deadline.summary(),
            "rejoins": self.failsafe.rejoins,
            "loop_wall_s": getattr(self, "loop_wall_s", 0.0),
            "safety": self.safety_summary(),
        }
        return series, extra


def subscribe(node: Node, world: World) -> None:
    """Every subscription of the world process; the handlers run on the main loop. One
    subscription per vehicle's cmd key, so each has its own bounded intake: a flood on one
    vehicle's key (in the router topology only that vehicle's user may put there) fills only
    its own share and never drops another vehicle's Commands, and keys of ids the scenario
    does not have are not delivered at all."""
    for vid in world.index:
        node.subscribe(node.keys.cmd(vid), Command, world.on_cmd, cap=VEHICLE_CAP)
    node.subscribe(node.keys.control, FleetControl, world.on_control)
    node.watch_alive(node.keys.alive_all, world.on_alive)


def main(node: Node, wait_for: list[str]) -> int:
    world = World(node, wait_for)
    subscribe(node, world)
    node.announce((node.keys.clock, node.keys.record, node.keys.progress))
    if not world.wait_startup():
        node.wait_timeouts["startup"] += 1
        node.write_outputs(None, {"error": "startup timeout"})
        return 1
    node.enter_realtime()
    world.run_loop()
    series, extra = world.outputs()
    node.write_outputs(series, extra)
    return 0
