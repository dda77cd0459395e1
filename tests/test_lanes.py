"""Lane-limit barriers over B-splines (4.19)-(4.21)."""

import numpy as np
import pytest

from shoal.errors import ScenarioError
from shoal.geometry.ellipse import Ellipse, ellipse_matrix
from shoal.geometry.lanes import (
    SplineCurve,
    curve_clearance,
    curve_crosses,
    lane_barrier,
    lanes_from_scenario,
)


def _dense(curve, n=200_001):
    rho = np.unique(np.r_[np.linspace(*curve.domain, n), curve.breaks])  # knots included
    return curve.point(rho)


def test_lane_barrier_is_the_global_minimum_over_dense_samples():
    rng = np.random.default_rng(10)
    for _ in range(100):
        curve = SplineCurve.from_control_points(rng.uniform(-5, 5, (7, 2)),
                                                int(rng.integers(1, 5)))
        pose = np.r_[rng.uniform(-3, 3, 2), rng.uniform(-3, 3)]
        axes = rng.uniform(0.5, 3, 2)
        d = _dense(curve) - pose[:2]
        brute = np.min(0.5 * np.einsum("ni,ij,nj->n", d, ellipse_matrix(pose[2], axes), d) - 0.5)
        h = lane_barrier(curve, pose, axes).h
        assert h <= brute + 1e-12
        assert h == pytest.approx(brute, abs=1e-6)


def test_lane_barrier_gradient_matches_finite_differences():
    rng = np.random.default_rng(11)
    curve = SplineCurve.from_control_points([[-10, 3], [-3, 2], [3, 4], [10, 3]], 3)
    axes = np.array([2.0, 1.2])
    for _ in range(20):
        pose = np.r_[rng.uniform(-6, 6), rng.uniform(-2, 0), rng.uniform(-3, 3)]
        lb = lane_barrier(curve, pose, axes)
        fd = np.zeros(3)
        for k in range(3):
            dp = np.zeros(3)
            dp[k] = 1e-6
            fd[k] = (lane_barrier(curve, pose + dp, axes).h
                     - lane_barrier(curve, pose - dp, axes).h) / 2e-6
        assert np.allclose(np.r_[lb.dh_dp, lb.dh_dphi], fd, rtol=1e-5, atol=1e-6)


def test_curve_crossing_and_clearance_of_a_straight_lane():
    lane = SplineCurve.from_control_points([[-20, 3], [0, 3], [20, 3]], 2)  # the line y = 3
    assert curve_clearance(lane, Ellipse.make([0, 0], [2.0, 1.2], 0.0)) == pytest.approx(1.8)
    assert curve_clearance(lane, Ellipse.make([0, 0], [2.0, 1.2], np.pi / 2)) == pytest.approx(1.0)
    crossing = Ellipse.make([0, 2], [2.0, 1.2], 0.0)
    assert curve_crosses(lane, crossing) and curve_clearance(lane, crossing) == 0.0


def test_curve_clearance_matches_dense_point_distances():
    rng = np.random.default_rng(12)
    curve = SplineCurve.from_control_points([[-10, 5], [-4, 1], [0, 6], [5, 2], [10, 7]], 3)
    pts = _dense(curve, 3001)
    for _ in range(3):
        e = Ellipse.make([rng.uniform(-5, 5), -3.0], rng.uniform(0.5, 1.5, 2), rng.uniform(-3, 3))
        ring = e.boundary(np.linspace(0, 2 * np.pi, 3000, endpoint=False))
        brute = np.min(np.linalg.norm(pts[:, None] - ring[None], axis=2))
        assert curve_clearance(e=e, curve=curve) == pytest.approx(brute, abs=1e-4)


def test_bad_lane_table_names_the_key():
    with pytest.raises(ScenarioError, match=r"lanes\[0\].control_points"):
        lanes_from_scenario({"lanes": [{"control_points": [[0, 0]], "degree": 3}]})
    with pytest.raises(ScenarioError, match=r"lanes\[1\].id"):
        lanes_from_scenario({"lanes": [{"id": 1, "control_points": [[0, 0], [1, 1]],
                                        "degree": 1},
                                       {"id": 1, "control_points": [[0, 0], [1, 1]],
                                        "degree": 1}]})
