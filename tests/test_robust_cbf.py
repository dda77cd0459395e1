"""Obstacle rows robust to the sea (docs/safety.md "Robust to the sea") against brute force,
integrated with the world's own FleetModel (autopilot lag) and disturbances drawn within the
bounds, measurements drawn within the error bounds:
* with no bound the row and its margin are the nominal (4.5) row and sampled_margin's;
* the curvature bound L2 holds for every command, lag state and disturbance sequence;
* one hold: any command the filter lets through keeps the true look-ahead point out;
* the whole manoeuvre: the vessel_obstacles_sea controller with the planner off, the worst
  current pushing toward the obstacle and measurement errors within their bound, never lets the
  true p_eps into the ellipse of its reach (so the hull never touches the obstacle).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from agents.controller import Observation
from agents.controllers import make_controller
from shoal.control.cbf import BarrierRow, obstacle_rows, safety_filter
from shoal.control.pf import offset_point
from shoal.control.planner import inflate
from shoal.control.robust_cbf import (
    SeaBounds,
    gaussian_bound,
    lookahead_point,
    rate_tightening,
    robust_obstacle_l2,
    robust_obstacle_row,
    value_tightening,
)
from shoal.control.sampled_margin import obstacle_l2, sampled_margin
from shoal.geometry.ellipse import Ellipse, box_corners, fit_to_box
from shoal.scenario import load
from simworld.dynamics import FleetModel
from simworld.perception import detect_from_scenario, obstacles_from_scenario
from simworld.safety import SafetyMonitor

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
SUBSTEPS = 100
ROUND = 1e-9


def _setup(*sets: str):
    sc = load(SCENARIOS / "vessel_obstacles_sea.toml", list(sets))
    ctrl = make_controller(sc["vehicles"][0], sc, "vehicles[0]")
    ob = sc["obstacles"][0]
    fit = fit_to_box(box_corners(np.asarray(ob["center"], float), ob["length"], ob["width"],
                                 ob["heading"]), ctrl.ratio)
    return sc, ctrl, fit


def _model(sc, tau: float) -> FleetModel:
    w = sc["world"]
    return FleetModel(np.zeros(1, bool), w["v_min"], w["v_max"], w["omega_max"], w["u_max"],
                      tau)


def _disc(rng: np.random.Generator, radius: float) -> np.ndarray:
    """A point within `radius` of 0, on the circle half the time (the worst errors)."""
    r = radius if rng.random() < 0.5 else radius * np.sqrt(rng.random())
    a = rng.uniform(-np.pi, np.pi)
    return r * np.array([np.cos(a), np.sin(a)])


def _true_state(rng, ctrl, e: Ellipse, level: tuple[float, float], tau: float) -> np.ndarray:
    """[x, y, psi, v, omega] whose look-ahead point q is at h in `level` of e, nu in the box."""
    k = np.sqrt(2.0 * rng.uniform(*level) + 1.0)
    ang = rng.uniform(-np.pi, np.pi)
    c, s = np.cos(e.angle), np.sin(e.angle)
    q = e.center + np.array([[c, -s], [s, c]]) @ (k * e.axes * [np.cos(ang), np.sin(ang)])
    nu = rng.uniform(ctrl.u_min, ctrl.u_max)
    phi = rng.uniform(-np.pi, np.pi)
    x = np.r_[0.0, 0.0, phi, nu]
    x[:2] = q - lookahead_point(x[:3], nu, float(ctrl.eps[0]), tau)
    return x


def _disturbance(rng, bounds: SeaBounds, toward: np.ndarray) -> tuple[np.ndarray, float]:
    """d_v with |d_v| <= d_v (at the bound toward `toward` a third of the time)."""
    if rng.random() < 1 / 3:
        d_v = bounds.d_v * toward / np.hypot(*toward)
    else:
        d_v = _disc(rng, bounds.d_v)
    return d_v, float(rng.uniform(-bounds.d_omega, bounds.d_omega))


def test_with_no_bound_the_row_is_the_nominal_row_and_margin():
    sc, ctrl, fit = _setup()
    rng = np.random.default_rng(0)
    for _ in range(200):
        e = inflate(fit, float(rng.uniform(0.5, 4.0)))
        pose = np.r_[e.center + rng.normal(0, 10, 2), rng.uniform(-np.pi, np.pi)]
        beta, m = float(rng.uniform(0.2, 5)), float(rng.uniform(0, 0.1))
        a, b, h = robust_obstacle_row(pose, rng.normal(0, 1, 2), 1.0, e.center, e.H, beta, m,
                                      SeaBounds(), 1.7, 1.0)
        row = obstacle_rows(pose, np.array([1.0, 0.0]), {1: e}, beta, m)[0]
        assert np.allclose(a, row.a, rtol=1e-12, atol=1e-12)
        assert np.isclose(b, row.b, rtol=1e-12, atol=1e-12) and np.isclose(h, row.h)
        T, v, w, b_o = 0.1, float(rng.uniform(0.5, 3)), float(rng.uniform(0.2, 2)), \
            float(min(e.axes))
        assert np.isclose(robust_obstacle_l2(T, v, 2 * v, w, 1.0, b_o, SeaBounds()),
                          obstacle_l2(T, v, w, 1.0, b_o), rtol=1e-12)


def test_the_generic_tightenings_bound_the_worst_error_of_any_quadratic_barrier():
    """rate_tightening / value_tightening (the terms other rows can reuse) on random quadratic
    barriers, convex or not (lip = |A|), with errors, rotations and disturbances drawn at and
    within their bounds."""
    rng = np.random.default_rng(5)
    for _ in range(2000):
        A = rng.normal(0, 1, (2, 2))
        A = A + A.T
        convex = rng.random() < 0.5
        if convex:
            A = A @ A
        c = rng.normal(0, 2, 2)
        lip = float(np.abs(np.linalg.eigvalsh(A)).max())
        x_hat = rng.normal(0, 3, 2)
        err, model, rate, dist = rng.uniform(0, 1, 4) * [1.0, 0.3, 3.0, 1.0]
        x = x_hat + _disc(rng, err)
        v_hat = _disc(rng, rate)
        ang = rng.uniform(-model, model)  # |R v - v| = 2 |sin(ang / 2)| |v| <= model |v|
        v = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]]) @ v_hat
        d = _disc(rng, dist)
        g_hat, g = A @ x_hat + c, A @ x + c
        g_norm = float(np.hypot(*g_hat))
        assert g @ (v + d) >= g_hat @ v_hat - rate_tightening(g_norm, lip, err, model, rate,
                                                               dist) - ROUND
        h = float(0.5 * x @ A @ x + c @ x)
        h_hat = float(0.5 * x_hat @ A @ x_hat + c @ x_hat)
        assert h >= h_hat - value_tightening(g_norm, lip, err, convex) - ROUND


def test_the_controller_grows_the_obstacle_by_reach_and_lag_and_uses_the_derived_margin():
    sc, ctrl, fit = _setup()
    ob = sc["obstacles"][0]
    corners = box_corners(np.asarray(ob["center"], float), ob["length"], ob["width"],
                          ob["heading"])
    e, m = ctrl._fit(corners)
    lag = 0.5 * np.hypot(1.7, 1.0)  # tau V with the world's box
    assert np.allclose(e.axes, inflate(fit, ctrl.reach + lag).axes)
    l2 = robust_obstacle_l2(0.1, 1.7, 3.4, 1.0, 1.0, float(min(e.axes)), ctrl.sea)
    assert m == sampled_margin(0.1, ctrl.beta, l2) and m > 0.0159  # above the lag-free one
    # the scenario's bounds are at least the derived ones for its [world] keys
    w, run = sc["world"], sc["run"]
    assert ctrl.sea.d_v >= np.hypot(*w["current"]) + gaussian_bound(
        w["gust_sigma"], int(run["duration"] * run["physics_rate"]), 0.01)
    assert ctrl.sea.position >= gaussian_bound(
        w["noise_position"], int(run["duration"] * run["control_rate"]), 0.01)
    assert ctrl.sea.tau == w["autopilot_tau"]


def _bounds_all(ctrl) -> SeaBounds:
    """The scenario's bounds plus a heading error and an angular disturbance (every term)."""
    return replace(ctrl.sea, heading=0.03, d_omega=0.05)


def test_curvature_bound_holds_with_lag_and_disturbances():
    sc, ctrl, fit = _setup()
    bounds = _bounds_all(ctrl)
    V = np.hypot(1.7, 1.0)
    e = inflate(fit, ctrl.reach + bounds.tau * V)
    T, rng = 0.1, np.random.default_rng(1)
    l2 = robust_obstacle_l2(T, 1.7, 3.4, 1.0, 1.0, float(min(e.axes)), bounds)
    model = _model(sc, bounds.tau)
    d_q = bounds.d_v + bounds.d_omega * (1.0 + bounds.tau * V)
    for _ in range(60):
        x = _true_state(rng, ctrl, e, (-0.05, 0.0), bounds.tau)
        u = np.where(rng.random(2) < 0.5, ctrl.u_min, ctrl.u_max) if rng.random() < 0.5 \
            else rng.uniform(ctrl.u_min, ctrl.u_max)
        exact = SeaBounds(tau=bounds.tau)  # true state: the row's a . u + drift is f(0)
        a, b0, h0 = robust_obstacle_row(x[:3], x[3:], 1.0, e.center, e.H, 0.0, 0.0, exact,
                                        1.7, 1.0)
        f0 = float(a @ u) + b0  # beta = 0, m = 0: b0 is the drift term
        q0 = lookahead_point(x[:3], x[3:], 1.0, bounds.tau)
        slope = f0 - np.hypot(*e.gradient(q0)) * d_q
        xs = x[None].copy()
        for k in range(1, SUBSTEPS + 1):
            d_v, d_w = _disturbance(rng, bounds, e.center - xs[0, :2])
            xs = model.step(xs, u[None], d_v[None], np.array([d_w]), T / SUBSTEPS)
            s = k * T / SUBSTEPS
            h = e.barrier(lookahead_point(xs[0, :3], xs[0, 3:], 1.0, bounds.tau))
            assert h >= h0 + s * slope - s * s * l2 / 2 - ROUND


def test_a_filtered_command_keeps_the_true_lookahead_point_out_over_the_hold():
    sc, ctrl, fit = _setup()
    bounds = _bounds_all(ctrl)
    V = np.hypot(1.7, 1.0)
    e = inflate(fit, ctrl.reach + bounds.tau * V)
    reach_ellipse = inflate(fit, ctrl.reach)
    T, rng = 0.1, np.random.default_rng(2)
    m = sampled_margin(T, ctrl.beta, robust_obstacle_l2(T, 1.7, 3.4, 1.0, 1.0,
                                                        float(min(e.axes)), bounds))
    model = _model(sc, bounds.tau)
    solved = 0
    for _ in range(300):
        x = _true_state(rng, ctrl, e, (0.0, 0.4), bounds.tau)
        pose = x[:3] + np.r_[_disc(rng, bounds.position),
                             rng.uniform(-bounds.heading, bounds.heading)]
        a, b, h = robust_obstacle_row(pose, x[3:], 1.0, e.center, e.H, ctrl.beta, m, bounds,
                                      1.7, 1.0)
        rows = [BarrierRow(a, b, h, 1, "obstacle")]
        u_pf = rng.uniform(ctrl.u_min, ctrl.u_max)
        out = safety_filter(u_pf, rows, ctrl.u_min, ctrl.u_max)
        if out.status == "fallback":  # a random state near the boundary may be unrecoverable
            continue
        solved += out.status == "solved"
        xs = x[None].copy()
        for _ in range(SUBSTEPS):
            d_v, d_w = _disturbance(rng, bounds, e.center - xs[0, :2])
            xs = model.step(xs, out.u[None], d_v[None], np.array([d_w]), T / SUBSTEPS)
            assert e.barrier(lookahead_point(xs[0, :3], xs[0, 3:], 1.0, bounds.tau)) >= -ROUND
            assert reach_ellipse.barrier(offset_point(xs[0, :3], ctrl.eps)) >= 0
    assert solved >= 100  # the row shaped the command in many cases, not only bypasses


def test_the_vessel_never_enters_the_obstacle_under_worst_case_sea():
    """vessel_obstacles_sea with the planner off (the filter alone avoids), the disturbance at
    its bound pushing toward the obstacle centre all the time, position errors drawn within
    their bound, the world's lag dynamics at the physics rate and its exact check."""
    sc, ctrl, fit = _setup("controller.planner=false", "vehicles.0.goals=[[120.0, 0.0]]")
    bounds = ctrl.sea
    obstacles = obstacles_from_scenario(sc)
    obst_poses = np.array([[*o.center, o.heading] for o in obstacles])
    reach_ellipse = inflate(fit, ctrl.reach)
    monitor, model = SafetyMonitor(sc), _model(sc, sc["world"]["autopilot_tau"])
    dt, sub = 0.1, int(sc["run"]["physics_rate"] / sc["run"]["control_rate"])
    rng = np.random.default_rng(3)
    x = np.r_[np.asarray(sc["vehicles"][0]["start"], float), 0.0, 0.0][None]
    h_min, statuses, t = np.inf, [], 0.0
    while t < 150.0 and ctrl.goal_index < 1:
        det = detect_from_scenario(obstacles, x[:, :3], t, sc["safety"]["sensor_range"])[0]
        pose = x[0, :3] + np.r_[_disc(rng, bounds.position), 0.0]
        out = ctrl.step(Observation(t=t, dt=dt, tick=0, pose=pose, vel=x[0, 3:].copy(),
                                    obstacles=det))
        statuses.append(out.qp.status)
        u = model.saturate(out.u[None])
        for _ in range(sub):
            toward = fit.center - x[0, :2]
            d_v = bounds.d_v * toward / np.hypot(*toward)  # the worst current there is
            x = model.step(x, u, d_v[None], np.zeros(1), dt / sub)
            t += dt / sub
            h_min = min(h_min, reach_ellipse.barrier(offset_point(x[0, :3], ctrl.eps)))
            monitor.check(t, x[:, :3], obst_poses)
    assert ctrl.goal_index == 1  # round the obstacle and on to the goal
    assert statuses.count("solved") > 50 and "fallback" not in statuses
    assert h_min >= 0  # p_eps never entered the ellipse of the hull's reach
    summary = monitor.summary()
    assert summary["violations"] == 0 and summary["min_clearance_m"] > 0
