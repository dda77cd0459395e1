"""Moving path following (thesis sec. 3.1-3.2): virtual point, MPF error, RMPF laws.

Pure math, planar case. Frames: x East, y North, headings counter-clockwise from East.
`psi` is the follower's heading, `psi_t` the target's; `p_d_t` is the path point in the target
frame, `grad_t` its derivative with respect to the path variable gamma.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from shoal.control.pf import delta_eps, pf_error, rot


def skew(w: float) -> np.ndarray:
    """S(w) = [[0, -w], [w, 0]] (planar cross product with w e_z)."""
    return np.array([[0.0, -w], [w, 0.0]])


def virtual_point(p_t: np.ndarray, psi_t: float, p_d_t: np.ndarray) -> np.ndarray:
    """p_d = p_t + R_t p_d^t(gamma) (3.1)."""
    return np.asarray(p_t, float) + rot(psi_t) @ p_d_t


def virtual_point_velocity(v_t: np.ndarray, psi_t: float, omega_t: float, p_d_t: np.ndarray,
                           grad_t: np.ndarray, gamma_dot: float) -> np.ndarray:
    """p_d_dot = v_t + R_t (grad p_d^t gamma_dot + S(omega_t) p_d^t) (3.2)."""
    return np.asarray(v_t, float) + rot(psi_t) @ (grad_t * gamma_dot + skew(omega_t) @ p_d_t)


def mpf_error(pose: np.ndarray, eps: np.ndarray, p_d: np.ndarray) -> np.ndarray:
    """e = R(psi)^T (p_eps - p_d(gamma, t)) (3.3)."""
    return pf_error(pose, eps, p_d)


def sliding_term(e: np.ndarray, rho: float, eps_w: float) -> np.ndarray:
    """w(e) = rho e/|e| if |e| >= eps_w, else rho e/eps_w (3.10): boundary layer eps_w."""
    n = math.hypot(e[0], e[1])
    return rho * e / max(n, eps_w)


def total_disturbance(psi: float, eps: np.ndarray, d_v: np.ndarray, d_omega: float) -> np.ndarray:
    """d = [R^T, s_eps] [d_v; d_omega], s_eps = [-eps_y, eps_x] (3.8), in the body frame."""
    return rot(psi).T @ d_v + np.array([-eps[1], eps[0]]) * d_omega


def rmpf_law(e: np.ndarray, psi: float, psi_t: float, p_d_t: np.ndarray, grad_t: np.ndarray,
             gamma_dot: float, v_t: np.ndarray, omega_t: float, kp: np.ndarray, eps: np.ndarray,
             rho: float = 0.0, eps_w: float = 0.5,
             d_hat: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """RMPF-FOSM (3.9)-(3.10); minus the body-frame disturbance estimate d_hat: (3.16).

    u = Delta_eps^+ ( -K_p e + R^T (v_t + R_t S(omega_t) p_d^t) + R^T R_t grad p_d^t gamma_dot
    - w(e) - d_hat ). rho = 0 and d_hat = None is the nominal MPF law. Returns (u, w).
    """
    r_t = rot(psi).T
    rt = rot(psi_t)
    w = sliding_term(e, rho, eps_w) if rho > 0 else np.zeros(2)
    rhs = (-kp @ e + r_t @ (np.asarray(v_t, float) + rt @ skew(omega_t) @ p_d_t)
           + r_t @ rt @ grad_t * gamma_dot - w)
    if d_hat is not None:
        rhs = rhs - d_hat
    return _delta_eps_pinv(float(eps[0]), float(eps[1])) @ rhs, w


@functools.lru_cache(maxsize=64)
def _delta_eps_pinv(eps_x: float, eps_y: float) -> np.ndarray:
    """Delta_eps^+ (2.25), the same for every step of a controller: computed once per eps."""
    out = np.linalg.pinv(delta_eps(np.array([eps_x, eps_y])))
    out.flags.writeable = False
    return out


def turning_override(e: np.ndarray, eps: np.ndarray, v_c: float, omega_c: float) -> np.ndarray:
    """Remark in sec. 3.3.1: u = [v_C, -sign([e]_y - eps_y) omega_C] while the law asks v_f < 0.

    The virtual point seen from the vehicle, in its body frame, is R^T (p_d - p) = eps - e, so it
    lies to the left when eps_y - e_y > 0: then turn counter-clockwise (omega > 0). That is the
    thesis' "clockwise if to the right, counter-clockwise if to the left". sign(0) counts as +.
    """
    side = eps[1] - e[1]
    return np.array([v_c, omega_c if side >= 0 else -omega_c])


def saturate(u: np.ndarray, v_min: float, v_max: float, omega_max: float) -> np.ndarray:
    """Actuator saturation of the unicycle command [v_f, omega] (sec. 3.3)."""
    return np.clip(u, [v_min, -omega_max], [v_max, omega_max])
