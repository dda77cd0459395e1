"""The fleet adapters clf_nominal / clf_adaptive / clf_rotating in a plain x += u dt loop."""

import tomllib

import numpy as np
import pytest

from agents.controller import Observation
from agents.controllers import make_controller
from shoal.errors import ScenarioError

SCENARIO = {"world": {"u_max": 5.0},
            "obstacles": [{"center": [0.0, 5.0], "axes": [1.0 / np.sqrt(0.14 / 1.0), 0.75],
                           "angle": 0.0}]}


def run(ctrl, x, steps=600, dt=0.05):
    x = np.array(x, float)
    hs = []
    for k in range(steps):
        out = ctrl.step(Observation(t=k * dt, dt=dt, tick=k, pose=np.array([*x, 0.0]),
                                    vel=np.zeros(2)))
        assert np.all(np.isfinite(out.u))
        x = x + dt * out.u
        hs.append(out.values["min_barrier"])
    return x, min(hs)


def test_nominal_avoids_obstacle_and_reaches_goal_from_below():
    ctrl = make_controller({"controller": "clf_nominal", "goals": [[0.0, 0.0]]}, SCENARIO, "v")
    x, hmin = run(ctrl, [3.0, 1.0])
    assert np.linalg.norm(x) < 1e-2 and hmin > -1e-3


def test_rotating_from_above_reaches_goal_neighbourhood():
    sc = {"world": {"u_max": 5.0}, "obstacles": [{"center": [0.0, 3.0], "axes": [1.5, 1.5]}]}
    veh = {"controller": "clf_rotating", "goals": [[0.0, 0.0]],
           "params": {"clf_hessian": [[6.0, 0.0], [0.0, 1.0]]}}
    x, hmin = run(make_controller(veh, sc, "v"), [0.2, 7.0], steps=1600)
    assert np.linalg.norm(x) < 0.1 and hmin > -1e-3


def test_missing_goal_is_a_scenario_error():
    with pytest.raises(ScenarioError, match="goals"):
        make_controller({"controller": "clf_nominal"}, SCENARIO, "vehicles[0]")


def test_scenario_file_names_integrator_and_adaptive():
    with open("scenarios/integrator_obstacles.toml", "rb") as f:
        sc = tomllib.load(f)
    assert all(v["model"] == "integrator" and v["controller"] == "clf_adaptive"
               for v in sc["vehicles"])
