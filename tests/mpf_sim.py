"""A tiny closed-loop simulation for the MPF tests: target and followers as Euler-integrated
unicycles, a constant current on the followers, target reports and path variables at 1 Hz."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from agents.controller import Neighbour, Observation, TargetReport
from agents.controllers import make_controller
from simworld.target import CircleTarget

PHASES = [0.0, 2 * np.pi / 3, -2 * np.pi / 3]
STARTS = [[40.0, -20.0, 0.0], [70.0, 10.0, 1.0], [50.0, 30.0, 2.0]]
TARGET_START = [60.0, 0.0, -np.pi / 2]  # on its 60 m clockwise circle, heading South


@dataclass
class Trace:
    t: np.ndarray
    values: list[list[dict[str, float]]] = field(default_factory=list)  # [vehicle][step]
    u: list[np.ndarray] = field(default_factory=list)  # [vehicle] (steps, 2)
    gamma: np.ndarray | None = None  # (steps, vehicles)
    target: np.ndarray | None = None  # (steps, 3) true target pose

    def series(self, i: int, name: str) -> np.ndarray:
        return np.array([v[name] for v in self.values[i]])


def simulate(controller: str, duration: float, n: int = 1, current=(0.1, 0.1),
             params: dict | None = None, starts=None, report_until: float = np.inf,
             report_from: float = 0.0, outage: tuple[float, float] | None = None) -> Trace:
    scenario = {"world": {"v_max": 1.7, "v_min": -1.7, "omega_max": 1.0},
                "controller": {"name": controller, **(params or {})},
                "targets": [{"start": list(TARGET_START)}]}
    vehicles = [{"id": i + 1, "controller": controller,
                 "path": {"kind": "circle", "center": [0.0, 0.0], "radius": 25.0,
                          "phase": PHASES[i]}} for i in range(n)]
    ctrls = [make_controller(v, scenario, f"vehicles[{i}]") for i, v in enumerate(vehicles)]
    target = CircleTarget(center=np.zeros(2))
    tp = np.array(TARGET_START)
    poses = [np.array(s, float) for s in (starts or STARTS)[:n]]
    dt, sub = 0.1, 5
    steps = int(round(duration / dt))
    tr = Trace(t=np.arange(steps) * dt, values=[[] for _ in range(n)])
    us = [np.zeros((steps, 2)) for _ in range(n)]
    gam = np.zeros((steps, n))
    tps = np.zeros((steps, 3))
    msgs: dict[int, Neighbour] = {}
    report, seq = None, 0
    for k in range(steps):
        t = k * dt
        new = False
        in_outage = outage is not None and outage[0] <= t < outage[1]
        if k % 10 == 0:
            if report_from <= t < report_until and not in_outage:
                seq += 1
                report, new = TargetReport(0, t, t, tp.copy(), seq), True
            for i, c in enumerate(ctrls):
                msgs[i + 1] = Neighbour(i + 1, t, t, c.gamma, 0.0, poses[i].copy(), np.zeros(2))
        cmd = []
        for i, c in enumerate(ctrls):
            nb = {j: m for j, m in msgs.items() if j != i + 1}
            out = c.step(Observation(t, dt, k, poses[i].copy(), np.zeros(2), nb, report, new))
            cmd.append(out.u)
            tr.values[i].append(out.values)
            us[i][k] = out.u
            gam[k, i] = out.gamma
        tps[k] = tp
        h = dt / sub
        for _ in range(sub):
            ut = target.command(tp)
            tp = tp + h * np.array([ut[0] * np.cos(tp[2]), ut[0] * np.sin(tp[2]), ut[1]])
            for i in range(n):
                p, u = poses[i], cmd[i]
                poses[i] = p + h * np.array([u[0] * np.cos(p[2]) + current[0],
                                             u[0] * np.sin(p[2]) + current[1], u[1]])
    tr.u, tr.gamma, tr.target = us, gam, tps
    return tr
