"""Moving path following (thesis sec. 3.1-3.2): virtual point, MPF error, RMPF laws.

Pure math, planar case. Frames: x East, y North, headings counter-clockwise from East.
`psi` is the follower's heading, `psi_t` the target's; `p_d_t` is the path point in the target
frame, `grad_t` its derivative with respect to the path variable gamma.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from shoal.control.pf import delta_eps
from shoal.geometry.frames import rot, skew


def virtual_point(p_t: np.ndarray, psi_t: float, p_d_t: np.ndarray) -> np.ndarray:
    """p_d = p_t + R_t p_d^t(gamma) (3.1)."""
    return np.array(virtual_point_xy(float(p_t[0]), float(p_t[1]), float(psi_t),
                                     float(p_d_t[0]), float(p_d_t[1])))


def virtual_point_xy(tx: float, ty: float, psi_t: float, pdx: float, pdy: float
                     ) -> tuple[float, float]:
    """(3.1) in plain floats (the controller's hot path; numpy costs more on 2-vectors)."""
    c, s = math.cos(psi_t), math.sin(psi_t)
    return tx + (c * pdx - s * pdy), ty + (s * pdx + c * pdy)


def virtual_point_velocity(v_t: np.ndarray, psi_t: float, omega_t: float, p_d_t: np.ndarray,
                           grad_t: np.ndarray, gamma_dot: float) -> np.ndarray:
    """p_d_dot = v_t + R_t (grad p_d^t gamma_dot + S(omega_t) p_d^t) (3.2)."""
    return np.asarray(v_t, float) + rot(psi_t) @ (grad_t * gamma_dot + skew(omega_t) @ p_d_t)


def mpf_error(pose: np.ndarray, eps: np.ndarray, p_d: np.ndarray) -> np.ndarray:
    """e = R(psi)^T (p_eps - p_d(gamma, t)) (3.3)."""
    return np.array(mpf_error_xy(float(pose[0]), float(pose[1]), float(pose[2]), float(eps[0]),
                                 float(eps[1]), float(p_d[0]), float(p_d[1])))


def mpf_error_xy(x: float, y: float, psi: float, eps_x: float, eps_y: float, pdx: float,
                 pdy: float) -> tuple[float, float]:
    """(3.3) in plain floats: e = R(psi)^T (p + R(psi) eps - p_d)."""
    c, s = math.cos(psi), math.sin(psi)
    dx = x + (c * eps_x - s * eps_y) - pdx
    dy = y + (s * eps_x + c * eps_y) - pdy
    return c * dx + s * dy, -s * dx + c * dy


def sliding_term(e: np.ndarray, rho: float, eps_w: float) -> np.ndarray:
    """w(e) = rho e/|e| if |e| >= eps_w, else rho e/eps_w (3.10): boundary layer eps_w."""
    return np.array(sliding_term_xy(float(e[0]), float(e[1]), rho, eps_w))


def sliding_term_xy(e_x: float, e_y: float, rho: float, eps_w: float) -> tuple[float, float]:
    """(3.10) in plain floats."""
    n = max(math.hypot(e_x, e_y), eps_w)
    return rho * e_x / n, rho * e_y / n


def total_disturbance(psi: float, eps: np.ndarray, d_v: np.ndarray, d_omega: float) -> np.ndarray:
    """d = [R^T, s_eps] [d_v; d_omega], s_eps = [-eps_y, eps_x] (3.8), in the body frame."""
    return np.array(total_disturbance_xy(float(psi), float(eps[0]), float(eps[1]),
                                         float(d_v[0]), float(d_v[1]), float(d_omega)))


def total_disturbance_xy(psi: float, eps_x: float, eps_y: float, dvx: float, dvy: float,
                         d_omega: float) -> tuple[float, float]:
    """(3.8) in plain floats."""
    c, s = math.cos(psi), math.sin(psi)
    return c * dvx + s * dvy - eps_y * d_omega, -s * dvx + c * dvy + eps_x * d_omega


def rmpf_law(e: np.ndarray, psi: float, psi_t: float, p_d_t: np.ndarray, grad_t: np.ndarray,
             gamma_dot: float, v_t: np.ndarray, omega_t: float, kp: np.ndarray, eps: np.ndarray,
             rho: float = 0.0, eps_w: float = 0.5,
             d_hat: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """RMPF-FOSM (3.9)-(3.10); minus the body-frame disturbance estimate d_hat: (3.16).

    u = Delta_eps^+ ( -K_p e + R^T (v_t + R_t S(omega_t) p_d^t) + R^T R_t grad p_d^t gamma_dot
    - w(e) - d_hat ). rho = 0 and d_hat = None is the nominal MPF law. Returns (u, w).
    """
    kp = np.asarray(kp, float)
    u0, u1, w0, w1 = rmpf_law_xy(
        float(e[0]), float(e[1]), float(psi), float(psi_t), float(p_d_t[0]), float(p_d_t[1]),
        float(grad_t[0]), float(grad_t[1]), float(gamma_dot), float(v_t[0]), float(v_t[1]),
        float(omega_t), (float(kp[0, 0]), float(kp[0, 1]), float(kp[1, 0]), float(kp[1, 1])),
        float(eps[0]), float(eps[1]), rho, eps_w,
        None if d_hat is None else (float(d_hat[0]), float(d_hat[1])))
    return np.array([u0, u1]), np.array([w0, w1])


def rmpf_law_xy(e_x: float, e_y: float, psi: float, psi_t: float, pdx: float, pdy: float,
                gx: float, gy: float, gamma_dot: float, vx: float, vy: float, omega_t: float,
                kp: tuple[float, float, float, float], eps_x: float, eps_y: float,
                rho: float = 0.0, eps_w: float = 0.5,
                d_hat: tuple[float, float] | None = None) -> tuple[float, float, float, float]:
    """`rmpf_law` (3.9)-(3.10), (3.16) in plain floats, kp = (K11, K12, K21, K22). Returns
    (v_f, omega, w_x, w_y)."""
    w0, w1 = sliding_term_xy(e_x, e_y, rho, eps_w) if rho > 0 else (0.0, 0.0)
    ct, st = math.cos(psi_t), math.sin(psi_t)
    # v_t + R_t S(omega_t) p_d^t + R_t grad p_d^t gamma_dot, inertial
    sx, sy = -omega_t * pdy, omega_t * pdx
    ix = vx + (ct * sx - st * sy) + (ct * gx - st * gy) * gamma_dot
    iy = vy + (st * sx + ct * sy) + (st * gx + ct * gy) * gamma_dot
    c, s = math.cos(psi), math.sin(psi)
    r0 = -(kp[0] * e_x + kp[1] * e_y) + (c * ix + s * iy) - w0
    r1 = -(kp[2] * e_x + kp[3] * e_y) + (-s * ix + c * iy) - w1
    if d_hat is not None:
        r0, r1 = r0 - d_hat[0], r1 - d_hat[1]
    m = _delta_eps_pinv(eps_x, eps_y)
    return m[0] * r0 + m[1] * r1, m[2] * r0 + m[3] * r1, w0, w1


@functools.lru_cache(maxsize=64)
def _delta_eps_pinv(eps_x: float, eps_y: float) -> tuple[float, float, float, float]:
    """Delta_eps^+ (2.25) as (m11, m12, m21, m22), the same for every step of a controller:
    computed once per eps."""
    return tuple(np.linalg.pinv(delta_eps(np.array([eps_x, eps_y]))).ravel().tolist())


def turning_override(e: np.ndarray, eps: np.ndarray, v_c: float, omega_c: float) -> np.ndarray:
    """Remark in sec. 3.3.1: u = [v_C, -sign([e]_y - eps_y) omega_C] while the law asks v_f < 0.

    The virtual point seen from the vehicle, in its body frame, is R^T (p_d - p) = eps - e, so it
    lies to the left when eps_y - e_y > 0: then turn counter-clockwise (omega > 0). That is the
    thesis' "clockwise if to the right, counter-clockwise if to the left". sign(0) counts as +.
    """
    return np.array(turning_override_xy(float(e[1]), float(eps[1]), v_c, omega_c))


def turning_override_xy(e_y: float, eps_y: float, v_c: float, omega_c: float
                        ) -> tuple[float, float]:
    """`turning_override` in plain floats."""
    return v_c, omega_c if eps_y - e_y >= 0 else -omega_c


def saturate(u: np.ndarray, v_min: float, v_max: float, omega_max: float) -> np.ndarray:
    """Actuator saturation of the unicycle command [v_f, omega] (sec. 3.3)."""
    return np.array(saturate_xy(float(u[0]), float(u[1]), v_min, v_max, omega_max))


def saturate_xy(v: float, omega: float, v_min: float, v_max: float, omega_max: float
                ) -> tuple[float, float]:
    """`saturate` in plain floats."""
    return min(max(v, v_min), v_max), min(max(omega, -omega_max), omega_max)
