"""Q-function analysis of the thesis' quadratic examples (acceptance facts 12, 15-17, 20)."""

from dataclasses import replace

import numpy as np
import numpy.polynomial.polynomial as npoly
import pytest

from shoal.equilibria.analysis import analyse
from shoal.equilibria.compatibility import is_compatible
from shoal.equilibria.pencil import analyse_pencil, lti_pencil, polynomials
from shoal.equilibria.problem_file import load_problem


def _analysis(name):
    return analyse(load_problem(f"problems/{name}.toml").problem)


def test_integrator_example_boundary_equilibria():  # fact 12
    c = _analysis("integrator").cbfs[0]
    pts = {tuple(np.round(p.x, 4)): p for p in c.points}
    assert set(pts) == {(0.0, 4.5), (-1.3748, 3.6), (1.3748, 3.6)}
    assert pts[(0.0, 4.5)].stable_thesis and pts[(0.0, 4.5)].stable_exact
    for k in ((-1.3748, 3.6), (1.3748, 3.6)):
        assert not pts[k].stable_thesis and not pts[k].stable_exact
    assert not c.compatible


def test_driftless_r3_single_unstable_root():  # fact 15
    c = _analysis("driftless_r3").cbfs[0]
    assert np.allclose(np.sort(c.q.eigenvalues.real), [1, 3, 5])
    assert c.q.q0 == pytest.approx(2.25)
    assert len(c.points) == 1
    e = c.points[0]
    assert e.lam == pytest.approx(8.1293, abs=1e-3)
    assert np.allclose(e.x, [1.1403, 1.5849, 1.2989], atol=1e-4)
    assert not e.stable_thesis and not e.stable_exact
    assert c.compatible


def test_lti_example_1_structure():  # fact 16
    c = _analysis("lti_ex1").cbfs[0]
    assert np.allclose(np.sort(c.q.eigenvalues.real), [1.2483, 31.5553], atol=1e-3)
    assert c.q.q0 == pytest.approx(49.75)
    lams = [p.lam for p in c.points]
    assert np.allclose(lams, [10.546, 24.214, 38.533], atol=1e-3)
    assert [p.stable for p in c.points] == [True, False, False]
    assert [p.stable_exact for p in c.points] == [True, False, False]
    (lo, hi), = c.q.nsd
    assert lo == -np.inf and lams[0] < hi < lams[1]
    assert hi == pytest.approx(17.715, abs=1e-3)
    assert not c.compatible


def test_lti_example_2_one_unstable_root():  # fact 17
    c = _analysis("lti_ex2").cbfs[0]
    assert np.all(np.abs(c.q.eigenvalues.imag) < 1e-9) and c.q.eigenvalues.size == 3
    assert c.q.q0 == pytest.approx(12.816)
    assert len(c.points) == 1 and c.points[0].lam == pytest.approx(74.40, abs=1e-2)
    assert not c.points[0].stable and not c.points[0].stable_exact
    assert c.compatible
    pen = c.q.pencil
    from shoal.equilibria.pencil import s_matrix, s_max_eig
    # NSD -> indefinite -> PSD
    assert s_max_eig(pen, 1.0) <= 0
    ev = np.linalg.eigvalsh(s_matrix(pen, 2.5))
    assert ev.min() < 0 < ev.max()
    assert np.linalg.eigvalsh(s_matrix(pen, 5.0)).min() >= 0


def test_polynomials_match_direct_determinant_and_q():
    rng = np.random.default_rng(1)
    for _ in range(20):
        n = int(rng.integers(2, 4))
        A = rng.normal(size=(n, n))
        B = rng.normal(size=(n, n))
        Hv = np.eye(n) + 0.3 * (lambda m: m @ m.T)(rng.normal(size=(n, n)))
        Hh = np.eye(n) + 0.3 * (lambda m: m @ m.T)(rng.normal(size=(n, n)))
        pen = lti_pencil(A, B, Hv, np.zeros(n), Hh, rng.normal(size=n) * 3, 1.0)
        po = polynomials(pen)
        for lam in rng.normal(size=3) * 5:
            d = np.linalg.det(pen.P(lam))
            assert npoly.polyval(lam, po.det) == pytest.approx(d, rel=1e-8, abs=1e-9)
            q = pen.q(lam)
            assert npoly.polyval(lam, po.numer) / d**2 == pytest.approx(q, rel=1e-6)


def test_q0_is_clf_centre_barrier_value():  # fact 20, Lemma 5.3.1 (i)
    rng = np.random.default_rng(2)
    for _ in range(20):
        Hh = (lambda m: m @ m.T + 0.1 * np.eye(2))(rng.normal(size=(2, 2)))
        xi = rng.normal(size=2) * 2
        pen = lti_pencil(-np.eye(2), np.eye(2), np.eye(2), np.zeros(2), Hh, xi, 1.0)
        a = analyse_pencil(pen)
        assert a.q0 == pytest.approx(xi @ Hh @ xi)
        assert (a.q0 >= 1) == (0.5 * xi @ Hh @ xi - 0.5 >= 0)


def test_singular_input_matrix_gives_no_spurious_roots():
    A = np.array([[0.0, 1.0], [-1.0, -1.0]])
    B = np.array([[0.0], [1.0]])
    Hh = np.array([[0.14, -0.16], [-0.16, 1.99]])
    pen = lti_pencil(A, B, np.array([[2.0, 0.3], [0.3, 1.0]]), np.zeros(2), Hh,
                     np.array([0.0, 5.0]), 1.0)
    a = analyse_pencil(pen)
    assert a.polys.det.size == 2  # deg |P| drops to 1: M is singular
    for e in a.equilibria:  # every reported root is a true boundary equilibrium
        assert abs(e.lam) < 1e6
        nu = e.x - pen.x_i
        assert nu @ Hh @ nu == pytest.approx(1.0, abs=1e-8)
        assert np.allclose(pen.P(e.lam) @ nu, pen.w, atol=1e-8)


def test_every_thesis_example_classifies_every_candidate_root():
    for name in ("integrator", "driftless_r3", "lti_ex1", "lti_ex2", "rotating_522"):
        for c in _analysis(name).cbfs:
            assert c.q.dropped == [] and c.compatible is not None, name


def test_a_root_beyond_the_search_is_reported_and_compatibility_is_unknown():
    """The integrator example with p = 1e7: its stable equilibrium (0, 4.5) sits at
    lambda = 6.75e7 (lambda scales with p for driftless problems), beyond ROOT_MAX."""
    pr = load_problem("problems/integrator.toml").problem
    c = analyse(replace(pr, p=1e7)).cbfs[0]
    assert not any(p.stable for p in c.points)  # the stable one is what was dropped
    assert c.q.dropped[0].lam == pytest.approx(6.75e7)
    assert c.compatible is None
    assert is_compatible(replace(pr, p=1e7), 0) is None
