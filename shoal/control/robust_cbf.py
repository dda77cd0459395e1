"""Obstacle CBF rows robust to the sea (docs/safety.md "Robust to the sea"): bounded velocity
and turn-rate disturbances, a bounded measurement error and the autopilot's first-order lag.

World model (2.20) with the inner loop as a first-order lag of time constant tau:
    p' = R(phi) [v, 0] + d_v,  phi' = omega + d_omega,  nu' = (u - nu) / tau,  nu = [v, omega],
|d_v| <= d_v_bound, |d_omega| <= d_omega_bound, measured position within `position` of p,
heading within `heading` of phi, nu measured exactly (the world sends its velocity state).

Look-ahead point (lag compensation): q = p_eps + tau R(phi) Delta_eps nu (2.23)-(2.25). Its
rate is the command's, plus a known drift and the disturbance:
    q' = R Delta u + tau omega R S Delta nu + d_q,   |d_q| <= d_v + d_omega (eps_x + tau V),
so the barrier (4.3) is applied to q with relative degree one in u, as in (4.5). |q - p_eps| <=
tau V (V = |[v, eps_x omega]| over the input box): the ellipse is grown by that (`lag_reach`),
so q outside keeps p_eps outside the ellipse (4.3) of the vessel's reach.

Tightened row (robust CBF): for every true state consistent with the measurement,
    dh/dt(t_k) >= -beta (h(t_k) - m),
with m the sampled-data margin of `robust_obstacle_l2` (docs/safety.md "Sampled-data
margins": m = T L2 / (2 beta)), so h(q) >= 0 over the whole hold and at every sample. Pure
numpy in, numpy out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SeaBounds:
    """What the rows are robust to (all >= 0; 0 everywhere is the nominal row (4.5))."""

    d_v: float = 0.0  # |current + gust| <= d_v, m/s
    d_omega: float = 0.0  # |angular disturbance| <= d_omega, rad/s
    position: float = 0.0  # |measured - true position| <= position, m
    heading: float = 0.0  # |measured - true heading| <= heading, rad
    tau: float = 0.0  # autopilot time constant, s (0: the command is tracked at once)

    def __post_init__(self) -> None:
        for name in ("d_v", "d_omega", "position", "heading", "tau"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")


def gaussian_bound(sigma: float, samples: int, p_exceed: float) -> float:
    """r sigma with P(any of `samples` draws of a 2-D vector with independent N(0, s^2)
    components, s <= sigma, has norm above r sigma) <= p_exceed: its norm is Rayleigh, so
    P(|x| > r sigma) <= exp(-r^2 / 2) per draw, and the union bound over the draws (whatever
    their correlation) gives r = sqrt(2 ln(samples / p_exceed))."""
    if not (sigma >= 0 and samples >= 1 and 0 < p_exceed < 1):
        raise ValueError("gaussian_bound needs sigma >= 0, samples >= 1, 0 < p_exceed < 1")
    return sigma * math.sqrt(2.0 * math.log(samples / p_exceed))


def box_speed(v_abs: float, omega: float, eps_x: float) -> float:
    """V = max |Delta_eps nu| = |[v, eps_x omega]| over the input box (2.25), m/s."""
    return math.hypot(v_abs, eps_x * omega)


def lag_reach(tau: float, v_abs: float, omega: float, eps_x: float) -> float:
    """max |q - p_eps| = tau V (m): the growth of the obstacle ellipse for the look-ahead
    point."""
    return tau * box_speed(v_abs, omega, eps_x)


def lookahead_point(pose: np.ndarray, vel: np.ndarray, eps_x: float, tau: float) -> np.ndarray:
    """q = p + R(phi) (eps + tau Delta_eps nu), nu = [v, omega] the velocity state."""
    c, s = math.cos(float(pose[2])), math.sin(float(pose[2]))
    rx, ry = eps_x + tau * float(vel[0]), tau * eps_x * float(vel[1])
    return np.array([float(pose[0]) + c * rx - s * ry, float(pose[1]) + s * rx + c * ry])


def rate_tightening(g_norm: float, lip: float, state_error: float, model_error: float,
                    rate: float, disturbance: float) -> float:
    """E >= the worst loss of dh/dt over the errors, for a row built at the measured state
    x_hat (|x - x_hat| <= state_error) with the gradient g = grad h(x_hat), |grad h(x) -
    grad h(x_hat)| <= lip |x - x_hat|, the commanded rate v of the state (|v| <= rate), the
    controller's input map off by at most model_error |v| (a heading error rotates it) and an
    additive disturbance of norm <= disturbance:
      grad h(x) . (v + d) >= g . v_hat - (|g| model_error + lip state_error) rate
                             - (|g| + lip state_error) disturbance."""
    return (g_norm * model_error + lip * state_error) * rate \
        + (g_norm + lip * state_error) * disturbance


def value_tightening(g_norm: float, lip: float, state_error: float, convex: bool) -> float:
    """h(x) >= h(x_hat) - this for |x - x_hat| <= state_error: |g| e + lip e^2 / 2 (Taylor),
    |g| e for a convex h (the quadratic term is >= 0)."""
    return g_norm * state_error + (0.0 if convex else 0.5 * lip * state_error * state_error)


def robust_obstacle_row(pose: np.ndarray, vel: np.ndarray, eps_x: float, center: np.ndarray,
                        H: np.ndarray, beta: float, margin: float, bounds: SeaBounds,
                        v_abs: float, omega: float) -> tuple[np.ndarray, float, float]:
    """(a, b, h): the row a . u + b >= 0 of the look-ahead point q against the ellipse
    (center, H) (4.3)-(4.5), measured pose `pose`, velocity state `vel`, input box
    |v| <= v_abs, |omega| <= omega. With g = H (q_hat - c), h = h(q_hat), lam = lam_max(H),
    e_q = position + heading |eps + tau Delta nu| (the error of q_hat):
      a = (R Delta_eps)' g                                        (4.5)
      drift = tau omega g' R S Delta_eps nu                        (lag: q' above)
      E = (|g| heading + lam e_q) W + (|g| + lam e_q) d_q          (worst errors, W >= |q' - d_q|)
      b = drift - E + beta (h - |g| e_q - m)                       (h - |g| e_q <= true h)
    For every true q within e_q and heading within `heading`, a . u + b >= 0 gives
    dh/dt >= -beta (h_true - m): h is quadratic with H > 0, so h_true >= h - |g| e_q and
    grad h_true = g + H (q - q_hat)."""
    tau = bounds.tau
    phi = float(pose[2])
    c, s = math.cos(phi), math.sin(phi)
    v, w = float(vel[0]), float(vel[1])
    rx, ry = eps_x + tau * v, tau * eps_x * w  # eps + tau Delta nu (body frame)
    dx = float(pose[0]) + c * rx - s * ry - float(center[0])
    dy = float(pose[1]) + s * rx + c * ry - float(center[1])
    gx = float(H[0, 0]) * dx + float(H[0, 1]) * dy
    gy = float(H[1, 0]) * dx + float(H[1, 1]) * dy
    h = 0.5 * (dx * gx + dy * gy) - 0.5  # (4.3) at q
    g_t, g_n = c * gx + s * gy, -s * gx + c * gy  # g along the heading and its normal
    a = np.array([g_t, eps_x * g_n])  # (R Delta_eps)' g
    drift = tau * w * (v * g_n - eps_x * w * g_t)  # tau omega g' R S Delta_eps nu
    g_norm = math.hypot(gx, gy)
    lam = float(np.linalg.eigvalsh(H)[-1])
    e_q = bounds.position + bounds.heading * math.hypot(rx, ry)
    V = box_speed(v_abs, omega, eps_x)
    W = V + tau * abs(w) * math.hypot(v, eps_x * w)
    d_q = bounds.d_v + bounds.d_omega * (eps_x + tau * V)
    err = rate_tightening(g_norm, lam, e_q, bounds.heading, W, d_q)
    h_low = h - value_tightening(g_norm, lam, e_q, convex=True)
    return a, drift - err + beta * (h_low - margin), h


def robust_obstacle_l2(period: float, v_abs: float, v_span: float, omega: float,
                       eps_x: float, b_obstacle: float, bounds: SeaBounds) -> float:
    """Bound L2 for the sampled margin m = T L2 / (2 beta) of the row above, the command held
    for `period` (zero-order hold), velocity state and command in the box (|v| <= v_abs,
    v_max - v_min = v_span, |omega| <= omega), ellipse minor semi-axis b_obstacle. With
    w = R Delta u + tau omega R S Delta nu (q' = w + d_q):
      h(t_k + s) - h_k = int grad h . w + int grad h . d_q,
      d/dt (grad h . w) = q' H w + grad h . w' >= -lam d_q W - (k / b) |w'|,
      int grad h . d_q >= -d_q (s |grad h_k| + lam (W + d_q) s^2 / 2),
    so L2 = (k / b) |w'| + lam d_q (2 W + d_q), lam = 1 / b^2, W = V (1 + tau omega),
      |w'| <= V ((omega + d_omega) (1 + tau omega) + 2 omega) + omega D   (tau > 0; nu' =
               (u - nu) / tau, D = |[v_span, 2 eps_x omega]| >= |Delta (u - nu)|),
      |w'| <= (omega + d_omega) V   (tau = 0: w = R Delta u, nu = u),
    k <= 1 + T (W + d_q) / b on a hold where h reaches 0. With no disturbance, noise or lag
    this is sampled_margin.obstacle_l2."""
    V = box_speed(v_abs, omega, eps_x)
    tau = bounds.tau
    W = V * (1.0 + tau * omega)
    d_q = bounds.d_v + bounds.d_omega * (eps_x + tau * V)
    turn = omega + bounds.d_omega
    if tau > 0:
        w_dot = V * (turn * (1.0 + tau * omega) + 2.0 * omega) \
            + omega * math.hypot(v_span, 2.0 * eps_x * omega)
    else:
        w_dot = turn * V
    k = 1.0 + period * (W + d_q) / b_obstacle
    lam = 1.0 / (b_obstacle * b_obstacle)
    return k / b_obstacle * w_dot + lam * d_q * (2.0 * W + d_q)
