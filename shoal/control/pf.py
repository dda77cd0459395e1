"""Path following of the offset point of a unicycle (thesis sec. 2.3.3 and 4.1)."""

from __future__ import annotations

import numpy as np

from shoal.geometry.frames import rot


def delta_eps(eps: np.ndarray) -> np.ndarray:
    """Delta_eps of (2.25): p_eps_dot = R(phi) Delta_eps u."""
    return np.array([[1.0, -eps[1]], [0.0, eps[0]]])


def offset_point(pose: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """p_eps = p + R(phi) eps (2.23)."""
    return pose[:2] + rot(pose[2]) @ eps


def pf_error(pose: np.ndarray, eps: np.ndarray, p_d: np.ndarray) -> np.ndarray:
    """Body-frame path-following error e = R(phi)^T (p_eps - p_d(gamma)) (2.26)."""
    return rot(pose[2]).T @ (offset_point(pose, eps) - p_d)


def path_variable_rate(e: np.ndarray, phi: float, grad_pd: np.ndarray, v_d: float,
                       k_e: float) -> float:
    """gamma_dot = v_d - k_e tanh(eta_e), eta_e = -e^T R(phi)^T grad p_d (4.1)-(4.2)."""
    eta_e = -float(e @ (rot(phi).T @ grad_pd))
    return v_d - k_e * np.tanh(eta_e)


def pf_law(e: np.ndarray, phi: float, grad_pd: np.ndarray, gamma_dot: float,
           kp: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """u = Delta_eps^{-1} (-K_p e + R(phi)^T grad p_d(gamma) gamma_dot) (2.28)."""
    return np.linalg.solve(delta_eps(eps), -kp @ e + rot(phi).T @ grad_pd * gamma_dot)
