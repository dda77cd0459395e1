"""Generalised QP (5.1), exact Jacobian, Thm 5.1.5, feasibility, the vectorised closed loop."""

import numpy as np
import pytest

from shoal.equilibria.analysis import analyse
from shoal.equilibria.functions import Linear, barrier
from shoal.equilibria.generalised_qp import (
    ControlAffineSystem,
    GeneralisedQP,
    closed_loop,
    is_feasible,
    solve_generalised_qp,
)
from shoal.equilibria.problem_file import load_problem
from shoal.equilibria.simulator import single_cbf_closed_loop
from shoal.equilibria.stability import closed_loop_jacobian


def test_kkt_multipliers_reproduce_solver_input():  # fact 9
    pr = load_problem("problems/lti_ex1.toml").problem
    qp = pr.generalised_qp()
    rng = np.random.default_rng(3)
    for x in rng.uniform([-4, 2], [4, 9], size=(30, 2)):
        if pr.barrier_values(x)[0, 0] <= 0:
            continue
        s = solve_generalised_qp(qp, x)
        u = -s.lam0 * qp.clf.grad(x) + s.lam[0] * qp.cbfs[0].grad(x)  # (5.15), B = I
        assert np.allclose(s.u, u, atol=1e-6)


@pytest.mark.parametrize("name", ["integrator", "lti_ex1"])
def test_exact_jacobian_matches_finite_differences(name):  # facts 10, 11
    pr = load_problem(f"problems/{name}.toml").problem
    qp = pr.generalised_qp()
    for p in analyse(pr).cbfs[0].points:
        J = closed_loop_jacobian(qp, p.x, [0], np.array([p.lam]), pr.p * pr.alpha
                                 * qp.clf.value(p.x))
        eps = 1e-6
        Jfd = np.array([(closed_loop(qp, p.x + eps * e) - closed_loop(qp, p.x - eps * e))
                        / (2 * eps) for e in np.eye(2)]).T
        assert np.allclose(J, Jfd, rtol=1e-4, atol=1e-4)
        gh = qp.cbfs[0].grad(p.x)
        assert np.allclose(gh @ J, -pr.beta(0) * gh, atol=1e-8)  # Thm 5.1.5


def test_feasibility_of_opposing_barriers():  # fact 14, Thm 5.1.1
    """Circles of radius 2.9 at (+-3, 0), g = [1; 0], x = (0, 1): L_g h1 = -L_g h2, so (5.2)
    with lam1 = lam2 reads (grad h1 + grad h2)' f + h1 + h2 >= 0, i.e. drift f = (0, -c) is
    feasible iff c <= (h1 + h2) / (2 / 2.9^2) = 0.795."""
    r2 = 2.9**2
    h1 = barrier(np.eye(2) / r2, np.array([-3.0, 0.0]))
    h2 = barrier(np.eye(2) / r2, np.array([3.0, 0.0]))
    x = np.array([0.0, 1.0])
    limit = (h1.value(x) + h2.value(x)) / (2.0 / r2)
    assert limit == pytest.approx(0.795, abs=1e-3)
    for c, feasible in ((0.5, True), (0.79, True), (0.80, False), (2.0, False)):
        system = ControlAffineSystem(lambda x, c=c: np.array([0.0, -c]),
                                     lambda x: np.zeros((2, 2)), lambda x: np.array([[1.0], [0.0]]))
        qp = GeneralisedQP(system, None, (h1, h2), betas=(Linear(1.0),) * 2)
        assert is_feasible(qp, x) == feasible


def test_vectorised_closed_loop_equals_solve_qp():
    for name in ("integrator", "lti_ex1"):
        pr = load_problem(f"problems/{name}.toml").problem
        qp = pr.generalised_qp()
        rng = np.random.default_rng(4)
        X = rng.uniform([-6, -4], [6, 9], size=(60, 2))
        X = X[pr.barrier_values(X)[:, 0] > 0.01]
        F = single_cbf_closed_loop(pr, X)
        for x, f in zip(X, F, strict=True):
            assert np.allclose(f, closed_loop(qp, x), atol=1e-6)
