"""Target KF (3.28): tracks the circling target from 1 Hz reports; fixed after 10 s silence."""

from __future__ import annotations

import numpy as np
from mpf_sim import simulate

from shoal.control.target_kf import TargetKF


def circle_target(t: np.ndarray, radius=60.0, speed=0.5):
    """Exact clockwise circle: pose and velocity at times t."""
    w = -speed / radius
    a = w * t
    pos = radius * np.column_stack([np.cos(a), np.sin(a)])
    vel = radius * w * np.column_stack([-np.sin(a), np.cos(a)])
    return pos, a - np.pi / 2, vel, w


def run_kf(duration=300.0, dt=0.1, noise=0.0, seed=0):
    rng = np.random.default_rng(seed)
    kf = TargetKF()
    t = np.arange(0, duration, dt)
    pos, psi, vel, w = circle_target(t)
    est = []
    for k, tk in enumerate(t):
        kf.predict(dt)
        if k % 10 == 0:
            z = np.array([*pos[k], psi[k]]) + noise * rng.standard_normal(3) * [1, 1, 0.01]
            kf.update(z, tk, k)
        est.append(kf.estimate(tk))
    return t, est, vel, w


def velocity_error(t, est, vel):
    return np.array([np.linalg.norm(e.v - v) for e, v in zip(est, vel, strict=True)])[t >= 100]


def test_kf_estimates_target_velocity_from_exact_1hz_reports():
    t, est, vel, w = run_kf()
    assert velocity_error(t, est, vel).max() < 0.05 * 0.5  # within 5% of the 0.5 m/s speed
    omega = np.array([e.omega for e in est])[t >= 100]
    assert np.abs(omega - w).max() < 0.05 * abs(w)
    assert not any(e.fixed for e in est[1:])


def test_kf_velocity_stays_useful_with_the_noise_it_assumes():
    # Reports with 0.3 m position noise (Sigma_m = 0.1 m^2): the mean velocity error stays
    # well below the target speed.
    t, est, vel, w = run_kf(noise=0.3)
    assert velocity_error(t, est, vel).mean() < 0.25 * 0.5


def test_heading_residual_is_wrapped_across_pi():
    kf = TargetKF()
    kf.update(np.array([0.0, 0.0, np.pi - 0.01]), 0.0)
    for k in range(1, 30):
        kf.predict(0.1)
        if k % 10 == 0:
            kf.update(np.array([0.0, 0.0, -np.pi + 0.01 * k / 10]), k * 0.1, k)
    est = kf.estimate(3.0)
    # The heading crossed +-pi by a few hundredths of a radian: no 2 pi swing in the estimate.
    assert abs(abs(est.pose[2]) - np.pi) < 0.1
    assert abs(est.omega) < 0.1


def test_target_is_fixed_after_10s_without_reports_and_recovers():
    kf = TargetKF()
    assert kf.estimate(0.0).fixed  # no report yet
    kf.update(np.array([5.0, 0.0, 0.0]), 0.0)
    for k in range(1, 200):
        kf.predict(0.1)
        t = k * 0.1
        if k % 10 == 0 and t <= 5.0:
            kf.update(np.array([5.0 + 0.5 * t, 0.0, 0.0]), t, k)
        est = kf.estimate(t)
        if k == 150:
            at_timeout = est.pose.copy()
        assert est.fixed == (t > 15.0 + 1e-9)
        if est.fixed:
            assert np.all(est.v == 0) and est.omega == 0
            held = est.pose
    assert np.all(held == at_timeout)  # frozen where it was at the timeout, not drifting
    kf.update(np.array([15.0, 0.0, 0.0]), 20.0, 999)
    assert not kf.estimate(20.0).fixed


def test_follower_holds_circle_around_last_target_position_during_outage():
    tr = simulate("fosm-do", 300.0, outage=(100.0, 160.0))
    fixed = tr.series(0, "target_fixed")
    t = tr.t
    # Last report at t = 99 s: fixed from 109 s until the first report after the outage.
    assert np.all(fixed[(t > 109.05) & (t < 160)] == 1.0)
    assert np.all(fixed[(t > 50) & (t < 109)] == 0.0)
    est = np.column_stack([tr.series(0, "target_est_x"), tr.series(0, "target_est_y")])
    held = est[(t > 111) & (t < 160)]
    assert np.ptp(held, axis=0).max() == 0.0  # a stationary circle
    # Recovers: tracks the moving target again once reports return.
    assert fixed[t > 161].max() == 0.0
    err = np.linalg.norm(est - tr.target[:, :2], axis=1)
    assert err[t > 220].max() < 1.5
    assert tr.series(0, "mpf_error")[t > 250].max() < 1.0
