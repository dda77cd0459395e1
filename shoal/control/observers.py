"""Linear disturbance observers (3.14)-(3.15) on position and heading, discretised explicitly.

Continuous observers (thesis sec. 3.2.2):
    p_hat_dot = R(psi) [v_f, 0] + d_v_hat + K1 (p - p_hat),  d_v_hat_dot = K2 (p - p_hat)
    psi_hat_dot = omega + d_omega_hat + k_w1 (psi - psi_hat), d_omega_hat_dot = k_w2 (psi - psi_hat)
The estimation error of each channel obeys s^2 + k1 s + k2 = 0; pole placement with a double pole
at -a (critically damped) gives k1 = 2a, k2 = a^2. A critically damped step response
1 - (1 + a t) e^{-a t} rises from 10% to 90% in 3.358/a, so a 20 s rise time gives a = 0.168 1/s,
k1 = 0.336 1/s, k2 = 0.0282 1/s^2 (the thesis gives only "critically damped, about 20 s").
Discretisation: explicit (forward) Euler at the control period dt, with the measurement and the
applied command of step k advancing the state from t_k to t_k+1 (stable for dt < 2/a = 12 s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shoal.geometry.frames import wrap_angle

RISE_FACTOR = 3.358  # 10-90% rise time of a critically damped 2nd-order system, times a


def critically_damped_gains(rise_time: float) -> tuple[float, float]:
    """(k1, k2) = (2a, a^2) with a = 3.358 / rise_time: double pole at -a."""
    a = RISE_FACTOR / rise_time
    return 2 * a, a * a


@dataclass(frozen=True)
class ObserverGains:
    k1: float  # position innovation gain, 1/s (K1 = k1 I)
    k2: float  # position disturbance gain, 1/s^2 (K2 = k2 I)
    kw1: float  # heading innovation gain, 1/s
    kw2: float  # heading disturbance gain, 1/s^2

    @classmethod
    def from_rise_time(cls, rise_time: float, rise_time_heading: float | None = None
                       ) -> ObserverGains:
        k1, k2 = critically_damped_gains(rise_time)
        kw1, kw2 = critically_damped_gains(rise_time_heading or rise_time)
        return cls(k1, k2, kw1, kw2)


@dataclass(frozen=True)
class ObserverState:
    p_hat: np.ndarray  # estimated position, m
    d_v_hat: np.ndarray  # estimated velocity disturbance (current), inertial frame, m/s
    psi_hat: float  # estimated heading, rad
    d_omega_hat: float  # estimated angular disturbance, rad/s

    @classmethod
    def start(cls, pose: np.ndarray) -> ObserverState:
        return cls(np.asarray(pose[:2], float).copy(), np.zeros(2), float(pose[2]), 0.0)


def observer_step(s: ObserverState, pose: np.ndarray, u: np.ndarray, g: ObserverGains,
                  dt: float) -> ObserverState:
    """One explicit Euler step of (3.14)-(3.15) from the measured pose and the applied u."""
    x, y, psi = float(pose[0]), float(pose[1]), float(pose[2])
    v, omega = float(u[0]), float(u[1])
    px, py = float(s.p_hat[0]), float(s.p_hat[1])
    dvx, dvy = float(s.d_v_hat[0]), float(s.d_v_hat[1])
    ex, ey = x - px, y - py
    e_psi = wrap_angle(psi - s.psi_hat)  # heading residual wrapped
    p_hat = np.array([px + dt * (math.cos(psi) * v + dvx + g.k1 * ex),  # (3.14)
                      py + dt * (math.sin(psi) * v + dvy + g.k1 * ey)])
    d_v_hat = np.array([dvx + dt * g.k2 * ex, dvy + dt * g.k2 * ey])  # (3.14)
    psi_hat = wrap_angle(s.psi_hat + dt * (omega + s.d_omega_hat + g.kw1 * e_psi))  # (3.15)
    d_omega_hat = s.d_omega_hat + dt * g.kw2 * e_psi  # (3.15)
    return ObserverState(p_hat, d_v_hat, psi_hat, d_omega_hat)
