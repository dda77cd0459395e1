"""Ellipse barriers (4.3), fitting (remark Fig. 4.2), pair barrier (4.11)-(4.16), exact tests."""

import numpy as np
import pytest

from shoal.geometry.ellipse import (
    Ellipse,
    box_corners,
    check_body_axes,
    clearance,
    dh_dphi,
    ellipse_matrix,
    fit_to_box,
    overlap,
    pair_barrier,
    point_distance,
)

RHO = np.linspace(0.0, 2 * np.pi, 100_000, endpoint=False)


def _random_pair(rng):
    pose_i = np.r_[rng.uniform(-3, 3, 2), rng.uniform(-np.pi, np.pi)]
    pose_j = np.r_[rng.uniform(-3, 3, 2), rng.uniform(-np.pi, np.pi)]
    return pose_i, rng.uniform(0.4, 2.5, 2), pose_j, rng.uniform(0.4, 2.5, 2)


def _brute_h(pose_i, axes_i, pose_j, axes_j):
    e_i = Ellipse.make(pose_i[:2], axes_i, pose_i[2])
    pts = Ellipse.make(pose_j[:2], axes_j, pose_j[2]).boundary(RHO)
    d = pts - e_i.center
    return float(np.min(0.5 * np.einsum("ni,ij,nj->n", d, e_i.H, d) - 0.5))


def test_pair_barrier_is_the_global_minimum_over_dense_samples():
    rng = np.random.default_rng(0)
    for _ in range(200):
        pi, ai, pj, aj = _random_pair(rng)
        h = pair_barrier(pi, ai, pj, aj).h
        brute = _brute_h(pi, ai, pj, aj)
        assert h <= brute + 1e-12  # never above any sample: no local minimum was taken
        assert h == pytest.approx(brute, abs=1e-6)


def test_boundary_of_own_ellipse_has_zero_barrier():
    e = Ellipse.make([1.0, -2.0], [2.0, 0.7], 0.4)
    pts = e.boundary(np.linspace(0, 2 * np.pi, 50))
    assert np.allclose([e.barrier(p) for p in pts], 0.0, atol=1e-12)


def test_pair_barrier_derivatives_match_finite_differences():
    rng = np.random.default_rng(1)
    step = 1e-6
    checked = 0
    for _ in range(60):
        pi, ai, pj, aj = _random_pair(rng)
        pb = pair_barrier(pi, ai, pj, aj)
        grad = np.r_[pb.dh_dpi, pb.dh_dphii, pb.dh_dpj, pb.dh_dphij]
        x = np.r_[pi, pj]
        fd = np.zeros(6)
        for k in range(6):
            xp, xm = x.copy(), x.copy()
            xp[k] += step
            xm[k] -= step
            fd[k] = (pair_barrier(xp[:3], ai, xp[3:], aj).h
                     - pair_barrier(xm[:3], ai, xm[3:], aj).h) / (2 * step)
        assert np.allclose(grad, fd, rtol=1e-5, atol=1e-6)
        checked += 1
    assert checked == 60


def test_heading_derivative_4_10_matches_finite_difference_and_vanishes_for_circles():
    rng = np.random.default_rng(2)
    for _ in range(50):
        axes, phi, delta = rng.uniform(0.5, 3, 2), rng.uniform(-3, 3), rng.uniform(-3, 3, 2)
        h = lambda f: 0.5 * delta @ ellipse_matrix(f, axes) @ delta - 0.5  # noqa: B023
        fd = (h(phi + 1e-6) - h(phi - 1e-6)) / 2e-6
        assert dh_dphi(delta, phi, axes) == pytest.approx(fd, rel=1e-6, abs=1e-9)
        assert dh_dphi(delta, phi, np.array([1.3, 1.3])) == 0.0


def test_circular_body_is_rejected_with_a_clear_message():
    with pytest.raises(ValueError, match="loses steering authority"):
        check_body_axes(np.array([1.5, 1.5]))
    assert np.array_equal(check_body_axes(np.array([2.0, 1.2])), [2.0, 1.2])


def test_fitted_ellipse_passes_through_corners_and_contains_the_rectangle():
    rng = np.random.default_rng(3)
    for _ in range(30):
        length, width = rng.uniform(1, 20), rng.uniform(0.5, 8)
        heading, k = rng.uniform(-3, 3), rng.uniform(0.3, 1.0)
        corners = box_corners(rng.uniform(-50, 50, 2), length, width, heading)
        e = fit_to_box(rng.permutation(corners), k)
        assert np.allclose([e.barrier(c) for c in corners], 0.0, atol=1e-9)
        assert e.axes[1] / e.axes[0] == pytest.approx(k)
        s = rng.uniform(0, 1, (500, 2))  # points inside the rectangle: convex combinations
        inside = corners[0] + np.outer(s[:, 0], corners[1] - corners[0]) \
            + np.outer(s[:, 1], corners[3] - corners[0])
        assert all(e.barrier(p) <= 1e-12 for p in inside)


def _polygon(e, n=2000):
    return e.boundary(np.linspace(0, 2 * np.pi, n, endpoint=False))


def test_overlap_matches_barrier_sign_and_containment():
    a = Ellipse.make([0.0, 0.0], [3.0, 1.0], 0.0)
    assert overlap(a, Ellipse.make([3.5, 0.0], [1.0, 0.6], 0.0))  # overlaps the tip
    assert not overlap(a, Ellipse.make([4.1, 0.0], [1.0, 0.6], 0.0))  # 0.1 m gap
    inner = Ellipse.make([0.5, 0.0], [0.5, 0.3], 1.0)
    assert overlap(a, inner) and overlap(inner, a)  # containment both ways round


def test_clearance_equals_brute_force_distance_for_separated_ellipses():
    rng = np.random.default_rng(4)
    for _ in range(10):
        e1 = Ellipse.make(rng.uniform(-2, 2, 2), rng.uniform(0.5, 2, 2), rng.uniform(-3, 3))
        e2 = Ellipse.make(rng.uniform(6, 9, 2), rng.uniform(0.5, 2, 2), rng.uniform(-3, 3))
        b1, b2 = _polygon(e1, 1500), _polygon(e2, 1500)
        brute = np.min(np.linalg.norm(b1[:, None] - b2[None], axis=2))
        # vertices lie on the boundaries, spacing <= 9 mm: brute force overshoots by O(mm^2)
        assert clearance(e1, e2) == pytest.approx(brute, abs=1e-4)
        assert clearance(e1, e2) <= brute + 1e-9


def test_clearance_is_minus_the_penetration_when_overlapping():
    a = Ellipse.make([0.0, 0.0], [3.0, 1.0], 0.0)
    b = Ellipse.make([3.5, 0.0], [1.0, 0.6], 0.0)  # x-ranges overlap by 0.5 m
    assert clearance(a, b) == pytest.approx(-0.5, abs=1e-6)


def test_point_distance_matches_dense_boundary_samples():
    e = Ellipse.make([1.0, 2.0], [3.0, 0.8], 0.7)
    rng = np.random.default_rng(5)
    pts = _polygon(e, 200_000)
    for q in rng.uniform(-8, 8, (20, 2)):
        brute = 0.0 if e.barrier(q) <= 0 else np.min(np.linalg.norm(pts - q, axis=1))
        assert point_distance(e, q) == pytest.approx(brute, abs=1e-6)
