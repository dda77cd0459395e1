"""The warm-up steps a vehicle process takes on a copy before its first tick
(agents/warmup.py): they must not change what the controller then does."""

import numpy as np
import pytest

from agents.controller import Neighbour, Observation
from agents.controllers import make_controller
from agents.warmup import warm_up
from shoal.scenario import load
from tests.fleet import SCENARIOS

# one scenario per controller family (pf, fosm-do MPF, cpf, safety_filter, clf_cbf, clf_*)
CASES = ["default", "mpf_auv", "cpf_crossing", "vessel_obstacles", "road_3way_6",
         "integrator_obstacles"]


def _steps(controller, scenario, vid):
    dt = 1.0 / float(scenario["run"]["control_rate"])
    vehicles = scenario["vehicles"]
    own = next(v for v in vehicles if v["id"] == vid)
    rng = np.random.default_rng(3)
    out = []
    for tick in range(3):
        nbs = {v["id"]: Neighbour(v["id"], tick * dt, tick * dt, 0.1 * tick, 0.5,
                                  np.array(v["start"], float) + [0.1 * tick, 0.0, 0.0],
                                  np.zeros(2)) for v in vehicles if v["id"] != vid}
        pose = np.array(own["start"], float) + rng.normal(0.0, 0.05, 3)
        o = controller.step(Observation(t=tick * dt, dt=dt, tick=tick, pose=pose,
                                        vel=np.zeros(2), neighbours=nbs if tick else {}))
        out.append((np.asarray(o.u, float), o.gamma, o.gamma_dot))
    return out


@pytest.mark.parametrize("name", CASES)
def test_a_warmed_controller_steps_exactly_as_a_fresh_one(name):
    scenario = load(SCENARIOS / f"{name}.toml")
    v = scenario["vehicles"][0]
    fresh = make_controller(v, scenario, "vehicles[0]")
    warmed = make_controller(v, scenario, "vehicles[0]")
    ms = warm_up(warmed, scenario, v["id"])
    assert ms is not None and ms > 0
    for (u1, g1, gd1), (u2, g2, gd2) in zip(_steps(fresh, scenario, v["id"]),
                                            _steps(warmed, scenario, v["id"]), strict=True):
        np.testing.assert_array_equal(u1, u2)
        assert (g1, gd1) == (g2, gd2)
