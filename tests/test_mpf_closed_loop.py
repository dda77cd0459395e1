"""Closed loop: the three MPF controllers follow a circle around the moving target in a current."""

from __future__ import annotations

import numpy as np
import pytest
from mpf_sim import simulate

from agents.controllers import make_controller
from shoal.errors import ScenarioError

CURRENT = np.array([0.1, 0.1])


@pytest.fixture(scope="module")
def traces():
    return {name: simulate(name, 400.0) for name in ("nominal", "fosm", "fosm-do")}


def steady(trace, name="mpf_error", after=250.0):
    return trace.series(0, name)[trace.t >= after]


def test_all_controllers_converge_to_the_moving_circle(traces):
    for name, tr in traces.items():
        e = tr.series(0, "mpf_error")
        assert e[0] > 10.0, name  # starts far from its virtual point
        assert steady(tr).max() < 1.0, name  # holds the moving circle within a metre


def test_robust_schemes_shrink_the_error_in_the_order_of_the_thesis(traces):
    mean = {name: steady(tr).mean() for name, tr in traces.items()}
    assert mean["fosm-do"] < mean["fosm"] < mean["nominal"]


def test_nominal_error_is_the_iss_bound_of_the_current(traces):
    # Nominal law: e_dot = -K_p e + d, so the steady error is |current| / k_p (K_p = 0.2 I).
    expected = np.hypot(*CURRENT) / 0.2
    assert steady(traces["nominal"]).mean() == pytest.approx(expected, rel=0.1)


def test_fosm_do_estimates_the_current(traces):
    tr = traces["fosm-do"]
    d_hat = np.column_stack([steady(tr, "d_hat_x"), steady(tr, "d_hat_y")])
    err = np.linalg.norm(d_hat - CURRENT, axis=1) / np.linalg.norm(CURRENT)
    assert err.max() < 0.2
    assert np.all(steady(traces["fosm"], "d_hat_x") == 0.0)  # no DO, no estimate


def test_override_turns_a_vehicle_that_faces_away_from_its_virtual_point():
    # Start 30 m past the virtual point, facing away: the law asks v_f < 0.
    tr = simulate("fosm", 120.0, starts=[[110.0, 0.0, 0.0]])
    ov = tr.series(0, "override")
    assert ov[0] == 1.0
    v_law = tr.series(0, "v_law")
    assert np.all(v_law[ov == 1.0] < 0) and np.all(tr.u[0][ov == 1.0, 0] == 1.7)
    assert np.all(tr.u[0][:, 0] >= 0)  # never backs up
    assert ov[-100:].sum() == 0  # it turned around and follows again
    assert tr.series(0, "mpf_error")[-1] < 2.0


def test_without_current_fosm_do_estimate_stays_near_zero():
    tr = simulate("fosm-do", 200.0, current=(0.0, 0.0))
    d_hat = np.hypot(tr.series(0, "d_hat_x"), tr.series(0, "d_hat_y"))
    assert d_hat[tr.t >= 100].max() < 0.03


@pytest.mark.parametrize("params, key", [({"eps": [0.0, 0.0]}, "eps"), ({"eps_w": 0.0}, "eps_w"),
                                         ({"kp": [0.2]}, "kp"), ({"rho": -1.0}, "rho"),
                                         ({"topology": [[1]]}, "topology")])
def test_bad_parameters_are_scenario_errors(params, key):
    vehicle = {"id": 1, "path": {"kind": "circle", "center": [0, 0], "radius": 25},
               "params": params}
    with pytest.raises(ScenarioError) as exc:
        make_controller({**vehicle, "controller": "fosm"}, {"world": {}}, "vehicles[0]")
    assert exc.value.key == f"vehicles[0].params.{key}"


def test_error_correction_slows_the_virtual_point_of_the_less_robust_laws(traces):
    # Once |e| is small, g_e -> 0 and gamma_dot -> v_d + g_omega = 1 + 0.5 * 25 / 60 m/s.
    # The nominal law's ISS offset (0.71 m) is large enough for g_e = -k_e tanh(eta_e) to eat
    # most of v_d under the 0.14 m/s current: its virtual point nearly stalls on the circle.
    rate = {}
    for name, tr in traces.items():
        late = tr.t >= 250
        g, t = tr.gamma[late, 0], tr.t[late]
        rate[name] = (g[-1] - g[0]) / (t[-1] - t[0])
    assert rate["fosm-do"] == pytest.approx(1 + 0.5 * 25 / 60, rel=0.05)
    assert rate["nominal"] < rate["fosm"] < rate["fosm-do"]
    assert rate["nominal"] < 0.5
