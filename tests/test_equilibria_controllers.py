"""Simulation cross-check and the controllers that avoid undesirable equilibria."""

import numpy as np
import pytest

from shoal.control.rk4 import rk4
from shoal.equilibria.analysis import analyse
from shoal.equilibria.compatibility import compatible_hessian, is_compatible, monotonicity_margin
from shoal.equilibria.controllers import (
    AdaptiveCLF,
    ControlFailure,
    RotatingCLF,
    nominal_control,
    rotating_from_problem,
)
from shoal.equilibria.problem_file import load_problem
from shoal.equilibria.simulator import ended_at, single_cbf_closed_loop


def test_200_random_initial_conditions_end_at_origin_or_stable_equilibrium():
    pr = load_problem("problems/integrator.toml").problem
    pts = analyse(pr).cbfs[0].points
    rng = np.random.default_rng(5)
    X0 = rng.uniform([-6, -4], [6, 8], size=(400, 2))
    X0 = X0[pr.barrier_values(X0)[:, 0] > 0][:200]
    assert len(X0) == 200
    traj = rk4(lambda X: single_cbf_closed_loop(pr, X), X0, 0.05, 1200)
    assert traj.shape == (1201, 200, 2)
    ends = [ended_at(x, pr.clf_center, [p.x for p in pts], 1e-2) for x in traj[-1]]
    assert "none" not in ends
    for e in ends:
        assert e == "origin" or pts[e].stable
    assert ends.count("origin") > 0 and ends.count("origin") < 200  # both outcomes occur
    assert pr.barrier_values(traj.reshape(-1, 2)).min() >= -1e-6


def test_nominal_qp_traps_lti_example_1_at_top_point():  # fact 22
    pr = load_problem("problems/lti_ex1.toml").problem
    for x0 in ([-0.5, 8.0], [0.5, 8.0]):
        tr = rk4(lambda x: pr.A @ x + pr.B @ nominal_control(pr, x), np.array(x0), 0.02, 1000)
        assert np.allclose(tr[-1], [-0.986, 5.584], atol=1e-3)


def test_adaptive_controller_escapes_trap():  # fact 24
    pr = load_problem("problems/lti_ex1.toml").problem
    ch = compatible_hessian(pr, 0)
    ad = AdaptiveCLF(pr, (ch.H,), 5.0)
    for x0 in ([-0.5, 8.0], [0.5, 8.0]):
        tr = rk4(ad.rhs, ad.initial_state(np.array(x0)), 0.02, 1000)
        assert np.linalg.norm(tr[-1, :2]) < 1e-2
        assert pr.barrier_values(tr[:, :2]).min() >= -1e-6
        L = np.zeros((2, 2))
        L[np.triu_indices(2)] = tr[-1, 2:]
        L = L + np.triu(L, 1).T
        assert np.linalg.norm(L @ L - pr.clf_hessian) < 1e-3  # back to H_Vr outside Omega_1


def test_compatible_hessian_satisfies_5130_constraints():  # fact 23
    pr = load_problem("problems/lti_ex1.toml").problem
    assert not is_compatible(pr, 0)
    ch = compatible_hessian(pr, 0)
    assert ch.changed and ch.compatible and is_compatible(pr, 0, ch.H)
    assert np.max(np.linalg.eigvalsh(ch.H @ pr.A + pr.A.T @ ch.H)) <= 0
    assert np.min(np.linalg.eigvalsh(ch.H)) > 0
    assert ch.barrier_margin >= -1e-6
    assert monotonicity_margin(pr.with_clf_hessian(ch.H).pencil(0)) >= -1e-6


def test_compatible_hessian_keeps_an_already_compatible_reference():
    pr = load_problem("problems/lti_ex2.toml").problem
    ch = compatible_hessian(pr, 0)
    assert not ch.changed
    assert np.array_equal(ch.H, pr.clf_hessian)


@pytest.mark.parametrize("x0", [(0.2, 7.0), (-1.0, 7.0), (2.0, 6.0)])
def test_rotating_clf_avoids_top_equilibrium(x0):  # fact 25, sigma = exp(-h^2)
    pf = load_problem("problems/rotating_522.toml")
    rot = rotating_from_problem(pf.problem, pf.rotating)
    tr = rk4(rot.rhs, np.array([*x0, 0.0]), 0.05, 1200)
    assert np.linalg.norm(tr[-1, :2]) < 0.1
    assert np.min(np.linalg.norm(tr[:, :2] - [0.0, 4.5], axis=1)[200:]) > 0.1
    assert pf.problem.barrier_values(tr[:, :2]).min() >= -1e-6


# V_r = 0.5 |x|^2 (isotropic: omega enters no row) and eps = 5: at (0.3, 3), inside the obstacle
# of radius 1.5 at (0, 3), both CBF rows of (5.113) act on u_x alone with opposite signs and
# cannot hold together (h = -1.08, h_D = -1.43): the QP is infeasible.
INFEASIBLE = (RotatingCLF(np.eye(2), np.array([0.0, 3.0]), 1.5, eps=5.0), np.array([0.3, 3.0]))


def test_a_rotating_qp_without_solution_says_so_and_applies_the_safe_command():
    law, x = INFEASIBLE
    r = law.step(x, 0.0)
    assert r.failed and r.status == "infeasible"
    assert np.array_equal(r.u, [0.0, 0.0]) and r.omega == law.omega_eps
    ok = law.step(np.array([0.2, 7.0]), 0.0)  # outside the obstacle: the QP is solved
    assert ok.status == "solved" and not ok.failed and np.linalg.norm(ok.u) > 0


def test_the_rotating_closed_loop_stops_at_a_failed_qp_instead_of_integrating_a_fallback():
    law, x = INFEASIBLE
    with pytest.raises(ControlFailure, match="infeasible") as exc:
        law.rhs(np.array([*x, 0.0]))
    assert exc.value.status == "infeasible"
