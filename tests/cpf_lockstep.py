"""An in-process model of a lockstep CPF fleet without serialised decisions (docs/cpf.md): every
vehicle solves tick k on its neighbours' PathInfo of tick k-1 (extrapolated by its age, as the
agents do), integrators x += u dt, and Algorithm 1 runs on the reports of tick k-1; each agent
receives the supervisor's new vector one or two ticks later (drawn from the seed), since the
supervisor is not lockstepped with the agents. The vehicle links lose PathInfo by the scenario's
`network.loss` (shoal.net.links.LinkModel, seeded per link as in the fleet): an agent then
keeps the last PathInfo it received from that neighbour, older than one tick."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from agents.controller import ControlOutput, Neighbour, Observation, QPReport
from agents.controllers import make_controller
from agents.still import StillNeighbours
from shoal.net.links import LinkModel, links_from_scenario
from shoal.results.deadlock import crossing_order, detect_deadlock
from shoal.scenario import load
from supervisor.priority import consistency_graph, consistent_priorities

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


@dataclass
class LockstepRun:
    t: np.ndarray
    x: dict[int, np.ndarray]  # (T, 2) vehicle positions at the ticks
    virtual: dict[int, np.ndarray]  # (T, 2) virtual points
    gamma: dict[int, np.ndarray]
    theta: dict[int, np.ndarray]
    fallbacks: int
    safety_distance: float
    order: list[int] = field(default_factory=list)  # crossing order
    deadlock: bool = False

    @staticmethod
    def _min_pair(xy: dict[int, np.ndarray]) -> float:
        ids = sorted(xy)
        return min(float(np.min(np.linalg.norm(xy[i] - xy[j], axis=1)))
                   for a, i in enumerate(ids) for j in ids[a + 1:])

    @property
    def min_distance(self) -> float:
        return self._min_pair(self.x)

    @property
    def min_virtual_distance(self) -> float:
        return self._min_pair(self.virtual)


def run_lockstep(scenario: str, duration: float, seed: int = 0,
                 overrides: list[str] | None = None,
                 outage: tuple[int, float, float] | None = None, tokens: bool = True
                 ) -> LockstepRun:
    """`outage` = (vehicle, t_gone, t_back): that agent is gone (no step, no PathInfo; the
    world stops its vehicle at once, u = 0) and comes back with its state; with `tokens` the
    others learn it from its liveliness token at the tick it goes and comes back
    (agents/still.py)."""
    scen = load(SCENARIOS / scenario, list(overrides or []))
    rng = np.random.default_rng(seed)
    dt = 1.0 / scen["run"]["control_rate"]
    ctrls = {v["id"]: make_controller(v, scen, f"vehicles[{k}]")
             for k, v in enumerate(scen["vehicles"])}
    desired = {v["id"]: v.get("priority", v["id"]) for v in scen["vehicles"]}
    gated = bool(scen.get("priorities", True))
    x = {v["id"]: np.array(v["start"][:2], float) for v in scen["vehicles"]}
    held = {i: dict(desired) for i in ctrls}  # the vector each agent holds
    pending: list[tuple[int, int, dict[int, int]]] = []  # (tick due, agent, vector)
    link_cfg = links_from_scenario(scen)
    links = {(j, i): LinkModel(link_cfg, seed, f"vehicle{j}->vehicle{i}")
             for i in ctrls for j in ctrls if i != j}
    heard: dict[int, dict[int, Neighbour]] = {i: {} for i in ctrls}  # i's last PathInfo of j
    last: dict[int, ControlOutput] = {}
    reports: dict[int, set[int]] = {}
    series: dict[str, dict[int, list]] = {k: {i: [] for i in ctrls}
                                          for k in ("x", "virtual", "gamma", "theta")}
    still = {i: StillNeighbours(dt, float(scen["world"]["failsafe_hold_s"])) for i in ctrls}
    fallbacks = 0
    ticks = int(round(duration / dt))
    for tick in range(ticks):
        t = tick * dt
        if gated and reports:
            vec = consistent_priorities(desired, consistency_graph(reports, nodes=desired))
            pending += [(tick + int(rng.integers(0, 2)), i, vec) for i in ctrls]
        pending, due = [p for p in pending if p[0] > tick], [p for p in pending if p[0] <= tick]
        for _, i, vec in due:
            held[i] = vec
        fresh: dict[int, ControlOutput] = {}
        gone = outage is not None and outage[1] <= t < outage[2]
        if outage is not None and tokens and tick in (round(outage[1] / dt), round(outage[2] / dt)):
            for i in ctrls:
                if i != outage[0]:
                    (still[i].gone if gone else still[i].back)(outage[0], t)
        for i in ctrls:
            if gone and i == outage[0]:
                continue
            for j, o in last.items():
                if j != i and links[j, i].deliver(t - dt) is not None:
                    still[i].prune(j, t - dt)
                    heard[i][j] = Neighbour(j, t - dt, t, o.gamma, o.gamma_dot,
                                            np.array([*x[j], 0.0]) - np.array([*o.u, 0.0]) * dt,
                                            o.u, dict(o.path_extra))
            nbs = dict(heard[i])
            obs = Observation(t, dt, tick, np.array([*x[i], 0.0]), np.zeros(2), nbs,
                              priorities=held[i] if gated else {}, still=still[i])
            fresh[i] = ctrls[i].step(obs)
        reports = {i: set(o.qp.active) | set(o.qp.active_gamma) for i, o in fresh.items()}
        if gone:  # the world stops the silent vehicle at once (failsafe_hold_s = 0)
            j = outage[0]
            fresh[j] = ControlOutput(np.zeros(2), float(ctrls[j].gamma), 0.0,
                                     qp=QPReport(status="bypass", solve_us=0.0))
        for i, o in fresh.items():
            fallbacks += int(o.qp.fallback)
            series["x"][i].append(x[i].copy())
            series["virtual"][i].append(ctrls[i].path.point(o.gamma))
            series["gamma"][i].append(o.gamma)
            series["theta"][i].append(o.gamma_dot)
            x[i] = x[i] + np.asarray(o.u, float) * dt
        last = {i: o for i, o in fresh.items() if not (gone and i == outage[0])}
    arr = {k: {i: np.array(v) for i, v in s.items()} for k, s in series.items()}
    tt = np.arange(ticks) * dt
    paths = {i: c.path for i, c in ctrls.items()}
    dirs = {i: p.tangent(0.0) for i, p in paths.items()}
    order = crossing_order(tt, arr["x"], np.zeros(2), dirs)["order"]
    dead = detect_deadlock(tt, arr["theta"], float(scen["controller"].get("v_d", 2.0)),
                           arr["x"], arr["gamma"], {i: p.length for i, p in paths.items()})
    return LockstepRun(tt, arr["x"], arr["virtual"], arr["gamma"], arr["theta"], fallbacks,
                       float(scen["cpf"]["safety_distance"]), order, bool(dead["detected"]))
