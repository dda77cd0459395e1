"""A vehicle's first control steps, taken on a copy before the process is announced.

A controller's first step pays once for what every later step reuses: piqp's workspace per
problem shape (shoal/control/qp.py keeps them per process), lazily imported modules and
numpy's first calls. On road_3way_6 a fresh clf_cbf step took 4.0 ms at tick 0 and 1.5-1.6 ms
at its first steps with five neighbours, against 0.8-1.1 ms once warmed (in-process, quiet
machine). In a fleet every vehicle takes that first step in the same tick, so realtime tick 0
was late (docs/performance.md, "Which ticks are late"). The copy steps on the start state
twice: with no neighbour heard (tick 0) and with every other vehicle at its start (tick 1).
"""

from __future__ import annotations

import copy
import time
from typing import Any

import numpy as np

from agents.controller import CONTROLLER_ERRORS, Controller, Neighbour, Observation


def warm_up(controller: Controller, scenario: dict[str, Any], vid: int) -> float | None:
    """Wall ms of two steps of a copy of `controller` on the scenario's start state; the copy
    is dropped. None if a step raised one of the errors the vehicle loop turns into a safe
    stop (the real step then reports it)."""
    dt = 1.0 / float(scenario["run"]["control_rate"])
    vehicles = scenario["vehicles"]
    own = next(v for v in vehicles if v["id"] == vid)
    pose = np.array(own["start"], float)
    others = {v["id"]: Neighbour(v["id"], 0.0, 0.0, 0.0, 0.0, np.array(v["start"], float),
                                 np.zeros(2)) for v in vehicles if v["id"] != vid}
    trial = copy.deepcopy(controller)
    t0 = time.perf_counter()
    try:
        for tick, neighbours in ((0, {}), (1, others)):
            trial.step(Observation(t=tick * dt, dt=dt, tick=tick, pose=pose.copy(),
                                   vel=np.zeros(2), neighbours=dict(neighbours)))
    except CONTROLLER_ERRORS:
        return None
    return (time.perf_counter() - t0) * 1e3
