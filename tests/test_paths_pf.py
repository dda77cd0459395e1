"""Path geometry and the PF law (2.28) with the path variable law (4.1)-(4.2)."""

import numpy as np
import pytest

from shoal.control.pf import offset_point, path_variable_rate, pf_error, pf_law, rot
from shoal.errors import ScenarioError
from shoal.geometry.paths import BSplinePath, Circle, Line, path_from_table
from simworld.dynamics import FleetModel

PATHS = [
    Line(np.array([0.0, 0.0]), np.array([30.0, 40.0])),
    Circle(np.array([1.0, -2.0]), 10.0, phase=0.3, clockwise=True),
    BSplinePath([[0, 0], [10, 0], [20, 10], [30, 10], [40, 0]], degree=3),
]


@pytest.mark.parametrize("path", PATHS, ids=["line", "circle", "bspline"])
def test_gamma_is_arc_length_and_tangent_is_its_derivative(path):
    g = np.linspace(0.5, 40.0, 60)
    pts = np.array([path.point(x) for x in g])
    chord = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assert np.allclose(chord, np.diff(g), rtol=2e-3)
    h = 1e-4
    for x in g[::7]:
        fd = (path.point(x + h) - path.point(x - h)) / (2 * h)
        assert np.allclose(path.tangent(x), fd, atol=1e-3)
        assert np.isclose(np.linalg.norm(path.tangent(x)), 1.0)
        fd2 = (path.tangent(x + h) - path.tangent(x - h)) / (2 * h)
        assert np.allclose(path.curvature_vec(x), fd2, atol=5e-3)


def test_circle_direction_and_curvature():
    c = Circle(np.zeros(2), 5.0)
    assert np.allclose(c.point(0.0), [5.0, 0.0])
    assert c.tangent(0.0)[1] > 0  # counter-clockwise by default
    assert np.isclose(np.linalg.norm(c.curvature_vec(1.0)), 1 / 5.0)
    assert Circle(np.zeros(2), 5.0, clockwise=True).tangent(0.0)[1] < 0


def test_bad_path_tables_name_the_key():
    with pytest.raises(ScenarioError, match=r"v\.path\.radius"):
        path_from_table({"kind": "circle", "center": [0, 0]}, "v.path")
    with pytest.raises(ScenarioError, match="unknown path kind"):
        path_from_table({"kind": "spiral"}, "v.path")
    with pytest.raises(ScenarioError, match="degree"):
        path_from_table({"kind": "bspline", "control_points": [[0, 0], [1, 1]], "degree": 3},
                        "v.path")


def test_lyapunov_rate_of_the_pf_law_is_minus_e_kp_e():
    """V = 0.5|e|^2 decreases as -e'K_p e (2.29) under the law (2.28), checked numerically."""
    kp, eps = np.diag([0.5, 0.3]), np.array([1.0, 0.0])
    path = PATHS[2]
    pose, gamma = np.array([3.0, 4.0, 0.4]), 5.0
    e = pf_error(pose, eps, path.point(gamma))
    gd = path_variable_rate(e, pose[2], path.tangent(gamma), 1.0, 0.5)
    u = pf_law(e, pose[2], path.tangent(gamma), gd, kp, eps)
    h = 1e-6
    pose2 = pose + h * np.array([u[0] * np.cos(pose[2]), u[0] * np.sin(pose[2]), u[1]])
    e2 = pf_error(pose2, eps, path.point(gamma + h * gd))
    v_dot = (0.5 * e2 @ e2 - 0.5 * e @ e) / h
    assert np.isclose(v_dot, -e @ kp @ e, rtol=1e-4)


def test_pf_law_converges_to_the_path_in_closed_loop():
    kp, eps = np.diag([0.5, 0.5]), np.array([1.0, 0.0])
    path = Circle(np.zeros(2), 10.0)
    m = FleetModel(np.zeros(1, bool), -1.7, 1.7, 1.0, 5.0, 0.0)
    x = np.array([[25.0, 5.0, 2.0, 0.0, 0.0]])
    gamma, errors = 0.0, []
    for _ in range(1500):
        e = pf_error(x[0, :3], eps, path.point(gamma))
        gd = path_variable_rate(e, x[0, 2], path.tangent(gamma), 1.0, 0.5)
        u = np.clip(pf_law(e, x[0, 2], path.tangent(gamma), gd, kp, eps), [-1.7, -1], [1.7, 1])
        x = m.step(x, m.saturate(u[None]), np.zeros((1, 2)), np.zeros(1), 0.1)
        gamma += gd * 0.1
        errors.append(np.linalg.norm(e))
    assert errors[0] > 10 and max(errors[-200:]) < 1e-3
    assert np.isclose(np.linalg.norm(offset_point(x[0, :3], eps)), 10.0, atol=1e-2)
    assert np.allclose(rot(0.3) @ rot(-0.3), np.eye(2))
