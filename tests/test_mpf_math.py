"""Pure MPF pieces: virtual point (3.1)-(3.2), sliding term (3.10), override sign, observers."""

from __future__ import annotations

import numpy as np
import pytest

from shoal.control.mpf import (
    mpf_error,
    rmpf_law,
    saturate,
    sliding_term,
    turning_override,
    virtual_point,
    virtual_point_velocity,
)
from shoal.control.observers import ObserverGains, ObserverState, observer_step


def test_virtual_point_velocity_is_the_derivative_of_the_virtual_point():
    p_t, psi_t, v_t, w_t = np.array([3.0, -2.0]), 0.7, np.array([0.4, -0.1]), 0.05
    r, g, gd = 25.0, 4.0, 1.2

    def pd(t):
        pdt = r * np.array([np.cos((g + gd * t) / r), np.sin((g + gd * t) / r)])
        return virtual_point(p_t + v_t * t, psi_t + w_t * t, pdt)

    h = 1e-6
    numeric = (pd(h) - pd(-h)) / (2 * h)
    pdt = r * np.array([np.cos(g / r), np.sin(g / r)])
    grad = np.array([-np.sin(g / r), np.cos(g / r)])
    assert virtual_point_velocity(v_t, psi_t, w_t, pdt, grad, gd) == pytest.approx(numeric,
                                                                                   abs=1e-6)


def test_sliding_term_has_norm_rho_outside_the_boundary_layer_and_is_linear_inside():
    assert np.linalg.norm(sliding_term(np.array([3.0, 4.0]), 0.2, 0.5)) == pytest.approx(0.2)
    assert sliding_term(np.array([0.1, 0.0]), 0.2, 0.5) == pytest.approx([0.04, 0.0])


def test_law_makes_the_error_decay_at_kp_without_disturbance():
    # With exact target velocities, e_dot = -K_p e - w: check by one small step of (3.7).
    pose = np.array([1.0, 2.0, 0.3])
    eps, kp = np.array([1.0, 0.0]), np.diag([0.2, 0.2])
    p_t, psi_t, v_t, w_t = np.array([0.5, 0.5]), 0.2, np.array([0.3, 0.1]), -0.01
    r, g, gd = 25.0, 2.0, 0.9
    pdt = lambda gg: r * np.array([np.cos(gg / r), np.sin(gg / r)])  # noqa: E731
    grad = np.array([-np.sin(g / r), np.cos(g / r)])
    e0 = mpf_error(pose, eps, virtual_point(p_t, psi_t, pdt(g)))
    u, w = rmpf_law(e0, pose[2], psi_t, pdt(g), grad, gd, v_t, w_t, kp, eps, rho=0.2, eps_w=0.5)
    h = 1e-5
    pose1 = pose + h * np.array([u[0] * np.cos(pose[2]), u[0] * np.sin(pose[2]), u[1]])
    e1 = mpf_error(pose1, eps, virtual_point(p_t + v_t * h, psi_t + w_t * h, pdt(g + gd * h)))
    e_dot = (e1 - e0) / h
    s = np.array([[0, -u[1]], [u[1], 0]])
    assert e_dot == pytest.approx(-s @ e0 - kp @ e0 - w, abs=1e-4)


@pytest.mark.parametrize("e_y, turn", [(-5.0, 1.0), (5.0, -1.0)])
def test_override_turns_toward_the_virtual_point(e_y, turn):
    # e = R^T (p_eps - p_d): e_y < 0 means the virtual point is to the left -> counter-clockwise.
    u = turning_override(np.array([3.0, e_y]), np.array([1.0, 0.0]), 1.7, 1.0)
    assert u[0] == 1.7 and u[1] == turn


def test_saturation_clips_each_command():
    assert saturate(np.array([3.0, -2.0]), 0.0, 1.7, 1.0) == pytest.approx([1.7, -1.0])


def test_observer_gains_give_a_20s_critically_damped_rise():
    g = ObserverGains.from_rise_time(20.0)
    assert g.k1 ** 2 == pytest.approx(4 * g.k2)  # double pole: critically damped
    # A vehicle at rest in a 0.1 m/s current: the estimate rises 10% -> 90% in about 20 s.
    dt, s, p = 0.1, ObserverState.start(np.zeros(3)), np.zeros(3)
    t, est = [], []
    for k in range(1500):
        s = observer_step(s, p, np.zeros(2), g, dt)
        p = p + dt * np.array([0.1, 0.0, 0.0])
        t.append((k + 1) * dt)
        est.append(s.d_v_hat[0] / 0.1)
    t, est = np.array(t), np.array(est)
    rise = t[np.argmax(est >= 0.9)] - t[np.argmax(est >= 0.1)]
    assert rise == pytest.approx(20.0, rel=0.05)
    assert est.max() < 1.01  # no overshoot
    assert est[-1] == pytest.approx(1.0, abs=1e-3)


def test_heading_observer_wraps_angle_differences():
    g = ObserverGains.from_rise_time(20.0)
    s = ObserverState(np.zeros(2), np.zeros(2), np.pi - 0.01, 0.0)
    s1 = observer_step(s, np.array([0.0, 0.0, -np.pi + 0.01]), np.zeros(2), g, 0.1)
    assert 0 < s1.d_omega_hat < 1e-3  # a +0.02 rad residual, not -2 pi
