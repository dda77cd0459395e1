"""B-spline motion planner (shoal/control/planner.py)."""

import numpy as np
import pytest

from shoal.control.planner import inflate, plan_path
from shoal.geometry.ellipse import Ellipse, box_corners, fit_to_box


def _dense_barrier(path, e):
    g = np.linspace(0.0, path.length, 4000)
    return min(e.barrier(path.point(x)) for x in g)


def test_without_obstacles_the_plan_is_the_straight_leg():
    plan = plan_path([0.0, 0.0], [50.0, 10.0], [], margin=2.0)
    assert plan.clear and plan.detours == 0
    assert plan.path.length == pytest.approx(np.hypot(50.0, 10.0), rel=1e-6)
    assert np.allclose(plan.path.point(plan.path.length), [50.0, 10.0])


def test_plan_goes_around_an_obstacle_on_the_leg_with_the_margin():
    obstacle = fit_to_box(box_corners([40.0, 1.0], 12.0, 5.0, 0.3), 0.6)
    plan = plan_path([0.0, 0.0], [100.0, 0.0], [obstacle], margin=3.0)
    assert plan.clear and plan.detours == 1
    assert np.allclose(plan.path.point(0.0), [0.0, 0.0])
    assert np.allclose(plan.path.point(plan.path.length), [100.0, 0.0])
    assert _dense_barrier(plan.path, inflate(obstacle, 3.0)) >= 0.0
    # the detour passes on the side away from the centre (centre above the leg: go below)
    mid = plan.path.point(np.argmin([abs(plan.path.point(g)[0] - 40.0)
                                     for g in np.linspace(0, plan.path.length, 400)])
                          * plan.path.length / 399)
    assert mid[1] < 0


def test_plan_clears_several_scattered_obstacles():
    obstacles = [fit_to_box(box_corners(c, 10.0, 4.0, h), 0.6)
                 for c, h in (([40, 2], 0.2), ([70, 12], -0.5), ([95, 4], 1.2), ([135, 12], 2.5))]
    plan = plan_path([0.0, 0.0], [160.0, 10.0], obstacles, margin=2.0)
    assert plan.clear and plan.detours >= 2
    assert all(_dense_barrier(plan.path, inflate(e, 2.0)) >= 0.0 for e in obstacles)


def test_inflated_ellipse_contains_every_point_within_the_margin():
    e = Ellipse.make([1.0, 2.0], [6.0, 2.0], 0.7)
    big = inflate(e, 1.5)
    rho = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    pts = e.boundary(rho)
    normals = np.array([e.gradient(p) / np.linalg.norm(e.gradient(p)) for p in pts])
    assert all(big.barrier(p) <= 1e-12 for p in pts + 1.5 * normals)
