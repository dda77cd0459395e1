"""The vehicle process loop: receive -> observe -> controller.step -> emit, on the main thread.

Each agent answers its own VehicleState of the world's tick-k Clock with a Command tagged k
(carrying the step's Diagnostics), and publishes PathInfo at network.path_rate (sim time).
The Clock also brings the target reports and this vehicle's detections. Messages from other
vehicles and from targets pass through the link emulation of shoal.net (loss and latency at the
receiving end, seeded per link) and are delivered to the controller when their sim time comes.

The handlers (`on_*`) run on the main loop (`Node.run_until`) and only fold a message into the
agent's state; a Clock makes its VehicleState the pending tick, which `run` steps once its
inputs are in (lockstep: the waits below, each bounded by PATH_WAIT_S and counted when it times
out).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from agents.controller import (
    CONTROLLER_ERRORS,
    ControlOutput,
    Neighbour,
    Observation,
    OwnResync,
    QPReport,
    TargetReport,
)
from agents.controllers import make_controller
from agents.gates import LockstepGates
from agents.links import LinkEmulation
from agents.still import StillNeighbours
from agents.warmup import warm_up
from proto import (
    Clock,
    Command,
    Diagnostics,
    Event,
    Obstacles,
    PathInfo,
    Priorities,
    TargetState,
    VehicleState,
)
from proto.keys import vehicle_id_of
from shoal.control.resync import closest_gamma, consensus_gamma
from shoal.defaults import setting
from shoal.net import links_from_scenario
from shoal.runtime.node import Node
from supervisor.priority import desired_priorities

SAFE_STOP = np.zeros(2)
PEERS_WAIT_S = 20.0  # wall s an agent waits for the recorder, then its peers, at start-up
PATH_WAIT_S = 0.5  # wall s an agent waits for a live neighbour's PathInfo of the last tick
WORLD_GONE_GRACE_S = 5.0  # wall s without the world's token before the agent gives up
WORLD_POLL_S = 0.25  # wall s between looks at a lost world's token and at the router


class Agent:
    def __init__(self, node: Node, vid: int) -> None:
        self.node, self.vid = node, vid
        sc = node.scenario
        index = next((i for i, v in enumerate(sc["vehicles"]) if v["id"] == vid), None)
        if index is None:
            raise SystemExit(f"agent: vehicle {vid} is not in the scenario")
        self.vehicle = sc["vehicles"][index]
        self.index = index  # its place in the Clock's states (the world keeps scenario order)
        self.controller = make_controller(self.vehicle, sc, f"vehicles[{index}]")
        self.dt = 1.0 / sc["run"]["control_rate"]
        self.path_period = 1.0 / sc["network"]["path_rate"]
        self.next_path_t = 0.0
        self.path_seq = 0
        self.links = LinkEmulation(links_from_scenario(sc), int(sc["run"]["seed"]))
        self.neighbours: dict[int, Neighbour] = {}
        self.target: TargetReport | None = None
        self.new_target = False
        self.obstacles: dict[int, np.ndarray] = {}
        self.new_obstacles = False
        self.priorities: dict[int, int] = {}
        self.priorities_t = -1.0  # sim time of the vector in use
        self.last_tick = -1  # the newest tick taken from a Clock
        self.pose = np.array(self.vehicle["start"], float)
        self.state: VehicleState | None = None  # the pending tick, not yet answered
        self.recorder_up = False
        self.warm_up_ms: float | None = None  # agents.warmup, before the first tick
        # the neighbours whose PathInfo the controller uses (None: all)
        self.path_sources: set[int] | None = getattr(self.controller, "path_sources", None)
        self.gates = LockstepGates(vid, [v["id"] for v in sc["vehicles"]], self.dt,
                                   self.path_period, self.path_sources, node.incarnation == 0)
        self.lockstep = sc["run"]["mode"] == "lockstep"
        self.still = StillNeighbours(self.dt, float(setting(sc, "world.failsafe_hold_s")))
        self.priority_order = bool(sc["network"]["priority_order"])
        self.desired_priority = desired_priorities(sc)
        self.log = node.series_log()
        self.qp_infeasible_reported = False
        self.last_u = np.zeros(2)
        self.world_seen = False
        self.supervisor_seen = False
        self.supervisor_lost_s: float | None = None  # sim time the supervisor went away
        self.t = 0.0
        self.world_up = False
        self.world_lost_at = 0.0  # monotonic s since the world's token is away with a router
        self.world_watched = False  # a look at the lost world is scheduled
        # a restarted agent re-initialises its path variable (docs/faults.md)
        self.resync_pending = node.incarnation > 0 and self.controller.resync

    # --- callbacks ---
    def on_path(self, key: str, msg: PathInfo) -> None:
        if msg.id != vehicle_id_of(key) or msg.id not in self.desired_priority:
            self.node.counters.reject(key, "foreign")  # not the key's vehicle, or no vehicle
            return
        if msg.id == self.vid:
            return
        self.gates.heard(msg.id, msg.t)
        if msg.extra.get("resync", 0.0) > 0.5:
            return  # a restarted neighbour still waiting for its gamma: nothing to use yet
        t_rx = self.links.deliver(f"vehicle{msg.id}->vehicle{self.vid}", msg.t, self.pose[:2],
                                  np.asarray(msg.pose[:2]))
        if t_rx is not None:  # sent during tick k: usable from tick k+1 on, never racing k,
            # except from a higher-priority vehicle in priority order (it decided first)
            first = self.priority_order and self._priority(msg.id) > self._priority(self.vid)
            self.links.queue(max(t_rx, msg.t + (0.0 if first else self.dt)), "path", msg)

    def _priority(self, vid: int) -> int:
        return self.priorities.get(vid, self.desired_priority.get(vid, vid))

    def on_agent_alive(self, key: str, up: bool) -> None:
        vid = int(key.rsplit("/", 1)[1])
        self.gates.agent_alive(vid, up)
        if vid != self.vid:  # agents/still.py: from the newest Clock received here
            t_new = max(self.t, self.state.t if self.state is not None else 0.0)
            (self.still.back if up else self.still.gone)(vid, t_new)

    def on_target(self, msg: TargetState) -> None:
        t_rx = self.links.deliver(f"target{msg.id}->vehicle{self.vid}", msg.t, self.pose[:2],
                                  np.asarray(msg.pose[:2]))
        if t_rx is not None:
            self.links.queue(t_rx, "target", msg)

    def on_obstacles(self, msg: Obstacles) -> None:
        corners = np.asarray(msg.corners, float).reshape(-1, 4, 2)
        for oid, c in zip(msg.ids, corners, strict=True):
            if oid not in self.obstacles:
                self.new_obstacles = True
            self.obstacles[oid] = c

    def on_priorities(self, key: str, msg: Priorities) -> None:
        if msg.t < self.priorities_t:
            self.node.counters.reject(key, "stale")  # older than the vector in use
            return
        self.priorities_t = msg.t
        self.priorities = {int(k): int(v) for k, v in msg.priorities.items()}

    def on_world_alive(self, key: str, up: bool) -> None:
        self.world_up = up
        if up:
            self.world_seen = True
        elif self.world_seen:
            # the world died, or this process was frozen past the lease, or the router is
            # away (docs/faults.md): stop only if the world's token stays away for the grace
            # period while a router is there to bring it
            self.world_lost_at = time.monotonic()
            if not self.world_watched:
                self.world_watched = True
                self.node.call_later(WORLD_POLL_S, self._world_gone)

    def _world_gone(self) -> None:
        if self.world_up:
            self.world_watched = False
            return
        if not self.node.bus.connected():  # no router: the way to the world is gone, not it
            self.world_lost_at = time.monotonic()
        if time.monotonic() - self.world_lost_at >= WORLD_GONE_GRACE_S:
            self.node.stop.set()
        else:
            self.node.call_later(WORLD_POLL_S, self._world_gone)

    def on_recorder_alive(self, key: str, up: bool) -> None:
        self.recorder_up = self.recorder_up or up

    def on_clock(self, key: str, msg: Clock) -> None:
        """The world's tick: its target reports and this vehicle's detections are folded in
        first, then this vehicle's state becomes the pending tick."""
        if msg.final:
            self.node.stop.set()  # the world ended the run: nothing left to answer
            return
        if msg.paused or not msg.states:
            return
        if msg.tick <= self.last_tick:
            self.node.counters.reject(key, "stale")  # a tick already taken: not the world's
            return
        self.last_tick = msg.tick
        for target in msg.targets:
            self.on_target(target)
        for det in msg.detections:
            if det.observer == self.vid:
                self.on_obstacles(det)
        state = msg.states[self.index] if self.index < len(msg.states) else None
        if state is None or state.id != self.vid:  # not in scenario order: look it up
            state = next((st for st in msg.states if st.id == self.vid), None)
        if state is not None:
            if self.state is not None:
                self.node.wait_timeouts["ticks_skipped"] += 1  # a newer tick came first
            self.state = state

    def on_supervisor_alive(self, key: str, up: bool) -> None:
        """The supervisor went away: keep the last priority vector, report the time."""
        if up:
            self.supervisor_seen = True
            return
        if not self.supervisor_seen or self.node.stop.is_set():
            return
        self.supervisor_lost_s = self.t
        self.node.publish(self.node.keys.events, Event(
            t=self.t, level="warning", source=f"agent-{self.vid}",
            text=f"supervisor lost; keeping priorities {self.priorities}"))

    def _deliver_due(self, t: float) -> None:
        for t_rx, kind, msg in self.links.due(t):
            if kind == "path":
                old = self.neighbours.get(msg.id)
                if old is None or msg.t >= old.t:
                    self.still.prune(msg.id, msg.t)
                    self.neighbours[msg.id] = Neighbour(
                        msg.id, msg.t, t_rx, msg.gamma, msg.gamma_dot, np.asarray(msg.pose),
                        np.asarray(msg.u), dict(msg.extra))
            else:
                if self.target is None or msg.t >= self.target.t:
                    self.target = TargetReport(msg.id, msg.t, t_rx, np.asarray(msg.pose),
                                               msg.seq)
                    self.new_target = True

    def _inputs_ready(self, msg: VehicleState) -> bool:
        return self.gates.neighbour_paths_ready(msg.t) and (
            not self.priority_order or self.gates.higher_priority_ready(msg.t, self._priority))

    def run(self) -> None:
        """receive -> observe -> step -> emit, until the stop flag."""
        run_until = self.node.run_until
        while run_until(lambda: self.state is not None):
            msg = self.state
            if self.lockstep and not run_until(lambda m=msg: self._inputs_ready(m), PATH_WAIT_S) \
                    and not self.node.stop.is_set():
                for name, ok in (("paths", self.gates.neighbour_paths_ready(msg.t)),
                                 ("priority", not self.priority_order
                                  or self.gates.higher_priority_ready(msg.t, self._priority))):
                    self.node.wait_timeouts[name] += not ok
            if self.node.stop.is_set():
                return
            msg, self.state = self.state, None  # the newest tick if one came meanwhile
            self.step(msg)

    def step(self, msg: VehicleState) -> None:
        self.pose = np.asarray(msg.pose)
        self.t = msg.t
        self._deliver_due(msg.t)
        obs = Observation(t=msg.t, dt=self.dt, tick=msg.tick, pose=self.pose,
                          vel=np.asarray(msg.vel), neighbours=dict(self.neighbours),
                          target=self.target, new_target=self.new_target,
                          obstacles=dict(self.obstacles), new_obstacles=self.new_obstacles,
                          priorities=dict(self.priorities), still=self.still)
        self.new_target = self.new_obstacles = False
        if self.resync_pending and not self.resync(obs):
            # coordinated, restarted, no neighbour heard yet: hold still (safe stop)
            gamma = float(self.controller.gamma)
            out = ControlOutput(u=SAFE_STOP.copy(), gamma=gamma, gamma_dot=0.0,
                                path_extra={"resync": 1.0})
        else:
            out = self.safe_step(obs)
        self.emit(msg, out)

    def resync(self, obs: Observation) -> bool:
        """Re-initialise a restarted agent's gamma: the controller's own rule (`OwnResync`:
        cpf keeps D_s from the neighbours' virtual points, the safety filter resumes its route),
        else the neighbours' consensus (coordinated controllers, once one is heard) or the
        closest point of its own finite path. True once done (or when none applies: it keeps
        gamma0)."""
        consensus = None
        if self.controller.coordinated:
            consensus = consensus_gamma(self.neighbours.values(), obs.t)
            if consensus is None:
                return False
        if isinstance(self.controller, OwnResync):
            gamma = self.controller.resync_gamma(obs, consensus)
            if gamma is None:
                return False
        elif consensus is not None:
            gamma = consensus
        else:
            path = getattr(self.controller, "path", None)
            length = float(getattr(path, "length", math.inf))
            if path is None or not math.isfinite(length):
                self.resync_pending = False
                return True
            gamma = closest_gamma(path, self.pose, length)
        self.controller.gamma = gamma
        self.resync_pending = False
        self.node.publish(self.node.keys.events, Event(
            t=obs.t, level="info", source=f"agent-{self.vid}",
            text=f"restarted: gamma re-initialised to {gamma:.3f}"))
        return True

    def safe_step(self, obs: Observation) -> ControlOutput:
        """controller.step, guarded: a non-finite or failing result becomes the safe stop."""
        try:
            out = self.controller.step(obs)
            ok = np.all(np.isfinite(out.u)) and math.isfinite(out.gamma) \
                and math.isfinite(out.gamma_dot)
        except CONTROLLER_ERRORS as exc:
            self.node.publish(self.node.keys.events, Event(
                t=obs.t, level="error", source=f"agent-{self.vid}",
                text=f"controller failed: {type(exc).__name__}: {exc}; safe stop"))
            out, ok = None, False
        if not ok:
            gamma = out.gamma if out is not None and math.isfinite(out.gamma) else 0.0
            out = ControlOutput(u=SAFE_STOP.copy(), gamma=gamma, gamma_dot=0.0,
                                qp=QPReport("fallback", 0.0, fallback=True))
        return out

    def emit(self, state: VehicleState, out: ControlOutput) -> None:
        node, keys = self.node, self.node.keys
        u = [float(out.u[0]), float(out.u[1])]
        self.last_u = np.asarray(u)
        fallback = bool(out.qp and out.qp.fallback)
        values = {k: float(v) for k, v in out.values.items() if math.isfinite(v)}
        values.setdefault("gamma", float(out.gamma))
        values.setdefault("gamma_dot", float(out.gamma_dot))
        qp = out.qp
        diag = Diagnostics(
            id=self.vid, tick=state.tick, t=state.t, values=values,
            qp_status=qp.status if qp else "", qp_solve_us=float(qp.solve_us) if qp else 0.0,
            active=list(qp.active) if qp else [], active_gamma=list(qp.active_gamma) if qp else [])
        path = None
        if state.t + 1e-9 >= self.next_path_t:  # on the fleet-wide schedule k * path_period
            self.next_path_t = (math.floor(state.t / self.path_period + 1e-6) + 1) \
                * self.path_period
            self.path_seq += 1
            path = PathInfo(
                id=self.vid, t=state.t, gamma=float(out.gamma), gamma_dot=float(out.gamma_dot),
                pose=[float(p) for p in state.pose], u=u, seq=self.path_seq,
                extra={k: float(v) for k, v in out.path_extra.items()})
        # the Command carries the PathInfo too: the world's TickRecord brings it to the
        # recorder, which then subscribes to no vehicle's key (docs/performance.md)
        node.publish(keys.cmd(self.vid), Command(id=self.vid, tick=state.tick, u=u,
                                                 fallback=fallback, diag=diag, path=path))
        if path is not None:
            node.publish(keys.path(self.vid), path)
        if qp and qp.status in ("infeasible", "fallback") and not self.qp_infeasible_reported:
            self.qp_infeasible_reported = True  # one Event per run; all are counted in series
            node.publish(keys.events, Event(t=state.t, level="warning", source=f"agent-{self.vid}",
                                            text=f"QP {qp.status}: fallback command applied"))
        self.log.append(t=state.t, u=u, gamma=out.gamma, gamma_dot=out.gamma_dot,
                        qp_status=qp.status if qp else "",
                        qp_solve_us=qp.solve_us if qp else np.nan,
                        fallback=float(fallback), **{f"v_{k}": v for k, v in values.items()})

    def outputs(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        return self.log.arrays(), {"links": self.links.counters(),
                                   "supervisor_lost_s": self.supervisor_lost_s,
                                   "warm_up_ms": self.warm_up_ms}


def subscribe(node: Node, agent: Agent) -> None:
    """Every subscription of a vehicle process; the handlers run on the main loop."""
    keys = node.keys
    for source in ["*"] if agent.path_sources is None else sorted(agent.path_sources):
        node.subscribe(keys.path(source), PathInfo, agent.on_path, remote_only=True)
    node.subscribe(keys.priorities, Priorities, agent.on_priorities)
    node.subscribe(keys.clock, Clock, agent.on_clock)
    node.watch_alive(keys.alive("world", 0), agent.on_world_alive)
    node.watch_alive(keys.alive("agent", "*"), agent.on_agent_alive)
    node.watch_alive(keys.alive("supervisor", 0), agent.on_supervisor_alive)
    # Seeing the recorder's token means its subscriptions reached this process (declared
    # first, same link): announce only then, so the first commands are recorded too.
    node.watch_alive(keys.alive("recorder", 0), agent.on_recorder_alive)


def main(node: Node, vid: int) -> int:
    agent = Agent(node, vid)
    agent.warm_up_ms = warm_up(agent.controller, node.scenario, vid)  # before the first tick
    subscribe(node, agent)
    if not node.run_until(lambda: agent.recorder_up, PEERS_WAIT_S) and not node.stop.is_set():
        node.wait_timeouts["recorder"] += 1  # announce anyway: the world decides
    node.announce((node.keys.cmd(vid), node.keys.path(vid)))
    if node.incarnation == 0 and not node.run_until(agent.gates.peers_reachable, PEERS_WAIT_S) \
            and not node.stop.is_set():
        node.wait_timeouts["peers"] += 1  # go on: the path waits are bounded and counted
    node.enter_realtime()
    agent.run()
    series, extra = agent.outputs()
    node.write_outputs(series, extra)
    return 0
