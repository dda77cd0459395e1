"""The fleet adapters clf_nominal / clf_adaptive / clf_rotating in a plain x += u dt loop."""

from pathlib import Path

import numpy as np
import pytest

from agents.controller import Observation
from agents.controllers import make_controller
from shoal.errors import ScenarioError
from shoal.scenario import load

ROOT = Path(__file__).resolve().parents[1]

SCENARIO = {"world": {"u_max": 5.0},
            "controller": {"obstacles": [{"center": [0.0, 5.0],
                                          "axes": [1.0 / np.sqrt(0.14 / 1.0), 0.75],
                                          "angle": 0.0}]}}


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
    sc = {"world": {"u_max": 5.0}}
    veh = {"controller": "clf_rotating", "goals": [[0.0, 0.0]],
           "params": {"clf_hessian": [[6.0, 0.0], [0.0, 1.0]],
                      "obstacles": [{"center": [0.0, 3.0], "axes": [1.5, 1.5]}]}}
    x, hmin = run(make_controller(veh, sc, "v"), [0.2, 7.0], steps=1600)
    assert np.linalg.norm(x) < 0.1 and hmin > -1e-3


def test_rotating_reports_an_infeasible_qp_and_stops():
    """Inside its obstacle (pushed there), isotropic V_r, eps = 5: QP (5.113) has no solution
    (tests/test_equilibria_controllers.py); the step says so and commands u = 0."""
    veh = {"controller": "clf_rotating", "goals": [[0.0, 0.0]],
           "params": {"eps": 5.0, "obstacles": [{"center": [0.0, 3.0], "axes": [1.5, 1.5]}]}}
    ctrl = make_controller(veh, {"world": {"u_max": 5.0}}, "v")
    out = ctrl.step(Observation(t=0.0, dt=0.1, tick=0, pose=np.array([0.3, 3.0, 0.0]),
                                vel=np.zeros(2)))
    assert out.qp.status == "infeasible" and out.qp.fallback
    assert np.array_equal(out.u, [0.0, 0.0])
    out = ctrl.step(Observation(t=0.1, dt=0.1, tick=1, pose=np.array([0.2, 7.0, 0.0]),
                                vel=np.zeros(2)))
    assert out.qp.status == "solved" and not out.qp.fallback and out.qp.solve_us > 0


def test_missing_goal_is_a_scenario_error():
    with pytest.raises(ScenarioError, match="goals"):
        make_controller({"controller": "clf_nominal"}, SCENARIO, "vehicles[0]")


def test_obstacle_without_axes_is_a_scenario_error_naming_the_key():
    sc = {"controller": {"obstacles": [{"center": [0.0, 3.0]}]}}
    with pytest.raises(ScenarioError, match=r"vehicles\[0\]\.params\.obstacles\[0\]"):
        make_controller({"controller": "clf_nominal", "goals": [[0.0, 0.0]]}, sc, "vehicles[0]")


def test_world_obstacle_tables_are_not_read_by_the_clf_controllers():
    """Top-level [[obstacles]] are the world's obstacle vessels (length/width boxes)."""
    sc = {"obstacles": [{"center": [0.0, 3.0], "length": 4.0, "width": 2.0}]}
    ctrl = make_controller({"controller": "clf_nominal", "goals": [[0.0, 0.0]]}, sc, "v")
    assert ctrl.problem.cbf_hessians == ()


def test_scenario_file_validates_and_uses_all_three_controllers():
    sc = load(ROOT / "scenarios" / "integrator_obstacles.toml")
    assert all(v["model"] == "integrator" for v in sc["vehicles"])
    assert {v["controller"] for v in sc["vehicles"]} == {"clf_adaptive", "clf_nominal",
                                                          "clf_rotating"}
