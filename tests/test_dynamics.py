"""World dynamics: RK4 against closed forms, disturbances, autopilot lag, saturation."""

import numpy as np

from simworld.dynamics import FleetModel, GaussMarkovGust


def model(n=1, integ=None, tau=0.0):
    integ = np.zeros(n, bool) if integ is None else np.asarray(integ)
    return FleetModel(integ, v_min=-2.0, v_max=2.0, omega_max=1.0, u_max=3.0, tau=tau)


def simulate(m, x, u, d_v, d_omega, t_end, dt):
    us = m.saturate(u)
    for _ in range(int(round(t_end / dt))):
        x = m.step(x, us, d_v, d_omega, dt)
    return x


def test_unicycle_turning_at_constant_rate_follows_the_closed_form_circle():
    v, w, t = 1.5, 0.3, 7.0
    x = simulate(model(), np.zeros((1, 5)), np.array([[v, w]]), np.zeros((1, 2)),
                 np.zeros(1), t, 0.02)
    expected = [v / w * np.sin(w * t), v / w * (1 - np.cos(w * t))]
    assert np.allclose(x[0, :2], expected, atol=1e-8)
    assert np.isclose(x[0, 2], w * t)


def test_rk4_error_shrinks_with_the_fourth_power_of_the_step():
    v, w, t = 1.0, 0.8, 5.0
    exact = np.array([v / w * np.sin(w * t), v / w * (1 - np.cos(w * t))])
    errs = [np.linalg.norm(simulate(model(), np.zeros((1, 5)), np.array([[v, w]]),
                                    np.zeros((1, 2)), np.zeros(1), t, dt)[0, :2] - exact)
            for dt in (0.5, 0.25)]
    assert 12 < errs[0] / errs[1] < 20  # ~16 for a fourth-order method


def test_current_and_angular_disturbance_drift_the_vehicle():
    x = simulate(model(), np.zeros((1, 5)), np.array([[0.0, 0.0]]), np.array([[0.1, -0.2]]),
                 np.array([0.05]), 10.0, 0.1)
    assert np.allclose(x[0, :3], [1.0, -2.0, 0.5])


def test_autopilot_lag_is_a_first_order_response():
    tau, t = 2.0, 3.0
    x = simulate(model(tau=tau), np.zeros((1, 5)), np.array([[1.0, 0.0]]), np.zeros((1, 2)),
                 np.zeros(1), t, 0.01)
    assert np.isclose(x[0, 3], 1 - np.exp(-t / tau), atol=1e-6)
    # position is the integral of the lagged speed
    assert np.isclose(x[0, 0], t - tau * (1 - np.exp(-t / tau)), atol=1e-5)


def test_saturation_limits_commands_per_model():
    m = model(2, integ=[False, True])
    us = m.saturate(np.array([[5.0, -4.0], [9.0, -9.0]]))
    assert np.allclose(us, [[2.0, -1.0], [3.0, -3.0]])


def test_integrator_moves_with_its_command_and_ignores_heading():
    m = model(1, integ=[True])
    x = simulate(m, np.zeros((1, 5)), np.array([[1.0, 2.0]]), np.zeros((1, 2)), np.zeros(1),
                 2.0, 0.1)
    assert np.allclose(x[0, :2], [2.0, 4.0])


def test_gauss_markov_gust_has_its_stationary_std():
    gust = GaussMarkovGust(0.2, 5.0, np.random.default_rng(1))
    g, samples = np.zeros((1, 2)), []
    for _ in range(40000):
        g = gust.step(g, 0.5)
        samples.append(g[0, 0])
    assert abs(np.std(samples[2000:]) - 0.2) < 0.02
