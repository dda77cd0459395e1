"""The optimised controller step gives the numbers of the implementation it replaced
(tests/reference, the code before the optimisation): lane and pair barrier minima, QP
solutions and whole controller steps, on random cases and on closed loops of every controller
(to 1e-9, the QP tolerance)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from reference import ellipse as ref_ellipse
from reference import lanes as ref_lanes
from reference import qp as ref_qp

from shoal.control.qp import solve_qp
from shoal.geometry import ellipse, lanes

ROOT = Path(__file__).resolve().parent.parent
TOL = 1e-9


def _close(a: float, b: float, tol: float = TOL) -> bool:
    return abs(a - b) <= tol * (1.0 + abs(a) + abs(b))


def _random_curve(rng: np.random.Generator) -> tuple[np.ndarray, int]:
    n = int(rng.integers(2, 16))
    degree = int(rng.integers(1, min(n, 6)))
    if rng.random() < 0.5:  # a road-like lane: long, gently curved
        x = np.sort(rng.uniform(-100, 100, n))
        pts = np.stack([x, 5 * np.sin(x / 20) + rng.normal(0, 0.5, n)], axis=1)
    else:  # anything: loops, cusps, repeated points
        pts = rng.normal(0, 10, (n, 2))
        if n > 2 and rng.random() < 0.2:
            pts[1] = pts[0]
    return pts, degree


def _random_H(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, float]:
    axes = rng.uniform(0.2, 5.0, 2)
    angle = float(rng.uniform(-4, 4))
    return axes, ref_ellipse.ellipse_matrix(angle, axes), angle


def test_lane_minimum_is_the_reference_minimum_on_random_splines():
    rng = np.random.default_rng(12)
    for _ in range(1500):
        pts, degree = _random_curve(rng)
        new = lanes.SplineCurve.from_control_points(pts, degree)
        ref = ref_lanes.SplineCurve.from_control_points(pts, degree)
        _, H, _ = _random_H(rng)
        if rng.random() < 0.1:  # min_quadratic takes any symmetric H (also indefinite)
            H = rng.normal(0, 1, (2, 2))
            H = H + H.T
        # centres near the curve, on it, and far away
        centre = pts[int(rng.integers(len(pts)))] + rng.normal(0, [1.0, 5.0, 50.0][
            int(rng.integers(3))], 2)
        h_new, rho_new = new.min_quadratic(H, centre)
        h_ref, rho_ref = ref.min_quadratic(H, centre)
        assert _close(h_new, h_ref), (h_new, h_ref)
        assert _close(rho_new, rho_ref), (rho_new, rho_ref)


def test_lane_barrier_and_derivatives_are_the_reference_ones():
    rng = np.random.default_rng(3)
    for _ in range(800):
        pts, degree = _random_curve(rng)
        new = lanes.SplineCurve.from_control_points(pts, degree)
        ref = ref_lanes.SplineCurve.from_control_points(pts, degree)
        axes = rng.uniform(0.3, 4.0, 2)
        pose = np.r_[pts[int(rng.integers(len(pts)))] + rng.normal(0, 4, 2),
                     rng.uniform(-7, 7)]
        a, b = lanes.lane_barrier(new, pose, axes), ref_lanes.lane_barrier(ref, pose, axes)
        assert _close(a.h, b.h) and _close(a.rho, b.rho)
        assert np.allclose(a.dh_dp, b.dh_dp, rtol=TOL, atol=TOL * (1 + abs(b.h)))
        assert _close(a.dh_dphi, b.dh_dphi)
        assert np.allclose(a.row(pose[2]), b.row(pose[2]), rtol=TOL, atol=TOL)


def test_curve_crossing_is_unchanged():
    rng = np.random.default_rng(8)
    for _ in range(300):
        pts, degree = _random_curve(rng)
        new = lanes.SplineCurve.from_control_points(pts, degree)
        ref = ref_lanes.SplineCurve.from_control_points(pts, degree)
        axes, _, angle = _random_H(rng)
        c = pts[int(rng.integers(len(pts)))] + rng.normal(0, 3, 2)
        e_new, e_ref = ellipse.Ellipse.make(c, axes, angle), ref_ellipse.Ellipse.make(
            c, axes, angle)
        h_ref = ref.min_quadratic(e_ref.H, e_ref.center)[0]
        if abs(h_ref) > 1e-9:  # away from tangency the sign is the same
            assert lanes.curve_crosses(new, e_new) == ref_lanes.curve_crosses(ref, e_ref)


def test_pair_barrier_is_the_reference_one():
    rng = np.random.default_rng(4)
    for _ in range(3000):
        ai, aj = rng.uniform(0.3, 4.0, 2), rng.uniform(0.3, 4.0, 2)
        if rng.random() < 0.1:
            aj[:] = aj[0]  # a circle (a grown stale neighbour)
        pi = np.r_[rng.normal(0, 5, 2), rng.uniform(-7, 7)]
        pj = np.r_[pi[:2] + rng.normal(0, [0.5, 3.0, 30.0][int(rng.integers(3))], 2),
                   rng.uniform(-7, 7)]
        a, b = ellipse.pair_barrier(pi, ai, pj, aj), ref_ellipse.pair_barrier(pi, ai, pj, aj)
        assert _close(a.h, b.h), (a.h, b.h)
        scale = TOL * (1 + np.abs(b.dh_dpi).max())
        for x, y in ((a.dh_dpi, b.dh_dpi), (a.dh_dpj, b.dh_dpj)):
            assert np.allclose(x, y, rtol=1e-7, atol=scale), (x, y)
        assert _close(a.dh_dphii, b.dh_dphii, 1e-7) and _close(a.dh_dphij, b.dh_dphij, 1e-7)


def _random_qp(rng: np.random.Generator) -> dict:
    n = int(rng.integers(1, 5))
    m = int(rng.integers(0, 9))
    L = rng.normal(0, 1, (n, n))
    kw: dict = {"P": L @ L.T + 0.1 * np.eye(n), "c": rng.normal(0, 1, n)}
    if m:
        kw["G"] = rng.normal(0, 1, (m, n))
        kw["h_u"] = rng.normal(1, 1, m)
        if rng.random() < 0.5:
            kw["h_l"] = np.where(rng.random(m) < 0.5, -np.inf, kw["h_u"] - rng.uniform(0, 3, m))
    if rng.random() < 0.7:
        kw["x_l"] = np.where(rng.random(n) < 0.2, -np.inf, -rng.uniform(0, 2, n))
        kw["x_u"] = np.where(rng.random(n) < 0.2, np.inf, rng.uniform(0, 2, n))
    return kw


def test_qp_solutions_and_statuses_are_the_reference_ones():
    rng = np.random.default_rng(9)
    for _ in range(1500):
        kw = _random_qp(rng)
        a, b = solve_qp(**kw), ref_qp.solve_qp(**kw)
        assert a.status == b.status
        if b.x is not None:
            assert np.allclose(a.x, b.x, rtol=0, atol=1e-8 * (1 + np.abs(b.x).max()))


@pytest.mark.parametrize("bad", ["nan_P", "inf_c", "nan_G", "nan_h_u", "nan_x_l", "shape"])
def test_qp_rejects_bad_input_before_the_solver(bad):
    kw = {"P": np.eye(2), "c": np.zeros(2), "G": np.ones((1, 2)), "h_u": np.ones(1),
          "x_l": -np.ones(2), "x_u": np.ones(2)}
    if bad == "nan_P":
        kw["P"] = np.array([[1.0, np.nan], [np.nan, 1.0]])
    elif bad == "inf_c":
        kw["c"] = np.array([np.inf, 0.0])
    elif bad == "nan_G":
        kw["G"] = np.array([[np.nan, 1.0]])
    elif bad == "nan_h_u":
        kw["h_u"] = np.array([np.nan])
    elif bad == "nan_x_l":
        kw["x_l"] = np.array([np.nan, -1.0])
    else:
        kw["G"] = np.ones((1, 3))
    res = solve_qp(**kw)
    assert res.status == "invalid_input" and res.x is None


def _cases():
    sys.path.insert(0, str(ROOT))
    from benchmarks import controllers
    return controllers


@pytest.mark.parametrize("name", ["pf", "nominal", "fosm", "fosm-do", "safety_filter",
                                  "clf_cbf", "cpf", "clf_nominal", "clf_adaptive",
                                  "clf_rotating"])
def test_controller_steps_are_the_reference_steps_in_closed_loop(name):
    """Each controller, stepped in the benchmark's closed loop next to its reference, gives
    the same command, path rate, diagnostics and QP report at every step."""
    bench = _cases()
    case = next(c for c in bench.cases() if c.name == name)
    timing = bench.Timing()
    steps = {"clf_cbf": 300, "cpf": 150}.get(name, 200)
    bench.closed_loop(case, steps, [bench._cls(bench.REFERENCE[name]),
                                    bench._cls(bench.CONTROLLERS[name])], timing)
    assert len(timing.new_us) == steps * len(case.scenario["vehicles"])
    assert timing.max_diff <= 1e-8, timing.max_diff


def test_kept_qp_solvers_give_the_numbers_of_a_new_solver():
    """solve_qp keeps one piqp solver per shape and sets it up again: interleaved shapes, an
    infeasible problem, rejected input and a cleared cache in between give bit for bit what
    a new solver per call (the reference) gives."""
    from shoal.control import qp

    rng = np.random.default_rng(21)
    problems = [_random_qp(rng) for _ in range(40)]
    infeasible = {"P": np.eye(2), "c": np.zeros(2), "G": np.array([[1.0, 0.0], [-1.0, 0.0]]),
                  "h_u": np.array([-1.0, -1.0])}  # x0 <= -1 and x0 >= 1
    for k in range(400):
        if k % 50 == 0:
            qp.reset_workspaces()
        kw = problems[int(rng.integers(len(problems)))] if k % 7 else infeasible
        if k % 13 == 0:
            assert solve_qp(np.eye(2), np.array([np.nan, 0.0])).status == "invalid_input"
        a, b = solve_qp(**kw), ref_qp.solve_qp(**kw)
        assert a.status == b.status and a.iterations == b.iterations
        if b.x is not None:
            assert np.array_equal(a.x, b.x)


def test_lane_minimum_with_straight_spans_is_the_global_minimum():
    """Evenly spaced collinear control points make straight inner spans, whose barrier
    polynomials drop in degree next to full-degree ones (the road's straight lanes). There the
    reference kept a rounding-level leading coefficient and missed the minimum (by up to 1e-2
    in h): the minimum found is attained, never above the reference's, and at or below a dense
    brute-force sampling of the curve."""
    rng = np.random.default_rng(13)
    for _ in range(400):
        n = int(rng.integers(4, 14))
        degree = int(rng.integers(2, min(n, 5)))
        a, d = rng.normal(0, 30, 2), rng.normal(0, 1, 2)
        pts = a + np.outer(np.linspace(0, 180, n), d / np.hypot(*d))
        k = int(rng.integers(n))
        pts[k:] += rng.normal(0, 8, 2) * (rng.random() < 0.5)  # a kink (or none)
        new = lanes.SplineCurve.from_control_points(pts, degree)
        ref = ref_lanes.SplineCurve.from_control_points(pts, degree)
        _, H, _ = _random_H(rng)
        centre = pts[int(rng.integers(n))] + rng.normal(0, [1.0, 5.0, 40.0][
            int(rng.integers(3))], 2)
        h_new, rho_new = new.min_quadratic(H, centre)
        h_ref, _ = ref.min_quadratic(H, centre)

        q = new.point(np.r_[rho_new, np.linspace(0.0, 1.0, 20001)]) - centre
        h = 0.5 * np.einsum("pi,ij,pj->p", q, H, q) - 0.5
        assert _close(float(h[0]), h_new)  # attained at rho_new
        assert h_new <= h_ref + TOL * (1 + abs(h_ref))
        assert h_new <= h[1:].min() + TOL * (1 + abs(h_new))


def _random_estimates(rng: np.random.Generator, k: int, centre: np.ndarray) -> list:
    from shoal.control.cpf import NeighbourEstimate
    out = []
    for j in range(k):
        x = centre + rng.normal(0, [0.6, 2.0, 8.0][int(rng.integers(3))], 2)
        x_d = x + rng.normal(0, 0.5, 2) * (rng.random() < 0.7)
        a = rng.uniform(0, 2 * np.pi)
        out.append(NeighbourEstimate(
            j + 2, x, rng.uniform(-3, 3, 2), float(rng.uniform(-2, 2)),
            float(rng.uniform(-3, 3)), x_d, np.array([np.cos(a), np.sin(a)]),
            mutual=bool(rng.random() < 0.3), consensus=bool(rng.random() < 0.8),
            theta_change=float(rng.uniform(0, 0.2) * (rng.random() < 0.5)),
            u_change=float(rng.uniform(0, 0.2) * (rng.random() < 0.5)),
            extra_distance=float(rng.uniform(0, 1) * (rng.random() < 0.2))))
    return out


def test_cpf_qps_are_the_reference_qps_on_random_cases():
    """The outer and inner CPF QPs (rows built as arrays, in floats) give the reference's
    rate, command, slack, barrier values, active rows, status and fallback on random
    neighbourhoods, with and without rate bounds."""
    from reference import cpf as ref_cpf

    from shoal.control.cpf import CpfGains, cooperative_rate, safe_pf_command
    rng = np.random.default_rng(31)
    for _ in range(600):
        gains = CpfGains(safety_distance=float(rng.uniform(0.5, 2)),
                         theta_max=[np.inf, 4.0, 0.5][int(rng.integers(3))],
                         u_max=[np.inf, 3.0][int(rng.integers(2))],
                         accel_max=[np.inf, 5.0][int(rng.integers(2))],
                         u_accel_max=[np.inf, 5.0][int(rng.integers(2))],
                         reciprocal=bool(rng.random() < 0.7))
        x = rng.normal(0, 3, 2)
        x_d = x + rng.normal(0, 1, 2)
        a = rng.uniform(0, 2 * np.pi)
        grad = np.array([np.cos(a), np.sin(a)])
        nbs = _random_estimates(rng, int(rng.integers(0, 8)), x)
        gamma, theta_prev = float(rng.uniform(-2, 2)), float(rng.uniform(-3, 3))
        prev = None if rng.random() < 0.3 else theta_prev
        u_prev = None if rng.random() < 0.3 else rng.uniform(-3, 3, 2)
        pairs = [(cooperative_rate(gamma, x_d, grad, nbs, gains, prev, 0.02),
                  ref_cpf.cooperative_rate(gamma, x_d, grad, nbs, gains, prev, 0.02))]
        theta = float(rng.uniform(-3, 3))
        pairs.append((safe_pf_command(x, x_d, grad, theta, nbs, gains, u_prev, 0.02),
                      ref_cpf.safe_pf_command(x, x_d, grad, theta, nbs, gains, u_prev, 0.02)))
        for new, ref in pairs:
            assert (new.status, new.fallback, new.active) == (ref.status, ref.fallback,
                                                               ref.active)
            assert np.allclose(new.value, ref.value, rtol=0, atol=TOL)
            assert _close(new.slack, ref.slack)
            assert new.barrier.keys() == ref.barrier.keys()
            assert all(_close(new.barrier[j], ref.barrier[j]) for j in ref.barrier)


def test_shared_rows_are_the_reference_rows_and_a_kept_nominal_is_the_minimiser():
    """The shared pair rows (4.30s)/(4.27s) give the reference's status, fallback, active rows
    and, where a QP is solved, its value and barrier values. Where the nominal value clipped
    to the box keeps every row, the filter returns it without a QP: the exact minimiser (the
    box projection of |v - v_nom|^2, and feasible), whose cost is at most that of the
    reference's piqp solution in the box (which approaches it only to piqp's tolerance: up to
    2e-7 measured with a clipped axis); the barrier values then differ by at most
    |v - v_ref|_1 (unit-norm rows)."""
    from reference import cpf_shared as ref_shared

    from shoal.control.cpf_shared import shared_command, shared_rate
    rng = np.random.default_rng(32)
    kept = solved = 0
    for _ in range(1500):
        x = rng.normal(0, 3, 2)
        a = rng.uniform(0, 2 * np.pi)
        grad = np.array([np.cos(a), np.sin(a)])
        nbs = _random_estimates(rng, int(rng.integers(0, 8)), x)
        beta, d_s = float(rng.uniform(1, 20)), float(rng.uniform(0.5, 2))
        u_max = [np.inf, 2.0][int(rng.integers(2))]
        prev, u_prev = float(rng.uniform(-3, 3)), rng.uniform(-3, 3, 2)
        nom, u_nom = float(rng.uniform(-5, 5)), rng.uniform(-5, 5, 2)
        for new, ref, v_nom, bound in (
                (shared_rate(nom, x, grad, nbs, beta, d_s, prev),
                 ref_shared.shared_rate(nom, x, grad, nbs, beta, d_s, prev),
                 np.array([nom]), np.inf),
                (shared_command(u_nom, x, nbs, beta, d_s, u_prev, u_max),
                 ref_shared.shared_command(u_nom, x, nbs, beta, d_s, u_prev, u_max),
                 u_nom, u_max)):
            assert (new.status, new.fallback, new.active) == (ref.status, ref.fallback,
                                                               ref.active)
            assert new.barrier.keys() == ref.barrier.keys()
            v, v_ref = np.atleast_1d(new.value), np.atleast_1d(ref.value)
            if new.solve_us == 0.0 and new.barrier:  # no QP: the clipped nominal
                kept += 1
                assert np.array_equal(v, np.clip(v_nom, -bound, bound))
                assert all(b >= 0 for b in new.barrier.values())
                # piqp's point may leave the box by its tolerance: its cost in the box
                v_box = np.clip(v_ref, -bound, bound)
                cost, cost_ref = ((v - v_nom) ** 2).sum(), ((v_box - v_nom) ** 2).sum()
                assert cost <= cost_ref + TOL * (1 + cost_ref)
                off = float(np.abs(v - v_ref).sum())
            else:
                solved += 1
                assert np.allclose(v, v_ref, rtol=0, atol=TOL)
                off = 0.0
            assert all(abs(new.barrier[j] - ref.barrier[j]) <= off + TOL * (
                1 + abs(ref.barrier[j])) for j in ref.barrier)
    assert kept > 300 and solved > 300  # both paths met


def test_clf_cbf_qp_is_the_reference_qp_on_random_rows():
    """(4.23) assembled in one array gives the reference's command, mu, status, active rows
    and fallback on random rows (vehicle, lane with and without a gauge, obstacle)."""
    from reference import cbf as ref_cbf

    from shoal.control.cbf import BarrierRow, clf_cbf_qp
    rng = np.random.default_rng(33)
    u_min, u_max = np.array([-1.0, -3.0]), np.array([10.0, 3.0])
    for _ in range(1000):
        rows, ref_rows = [], []
        gauge = rng.random() < 0.6
        for i in range(int(rng.integers(0, 7))):
            kind = ["vehicle", "lane", "obstacle"][int(rng.integers(3))]
            a = rng.normal(0, 3, 2)
            h = float(rng.uniform(-0.2, 5))
            g = float(rng.uniform(0, 2)) if kind == "lane" and gauge else 0.0
            args = (a, float(rng.uniform(0.2, 5)) * h, h, i + 1, kind, g)
            rows.append(BarrierRow(*args))
            ref_rows.append(ref_cbf.BarrierRow(*args))
        clf = (rng.normal(0, 3, 2), float(rng.normal(0, 10)))
        q = float(rng.uniform(1, 200))
        new = clf_cbf_qp(clf, rows, q, u_min, u_max)
        ref = ref_cbf.clf_cbf_qp(clf, ref_rows, q, u_min, u_max)
        assert (new.status, new.qp_status, new.fallback, new.active) == (
            ref.status, ref.qp_status, ref.fallback, ref.active)
        assert np.array_equal(new.u, ref.u) and new.mu == ref.mu
