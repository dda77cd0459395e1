"""Cooperative MPF path-variable dynamics (3.4)-(3.5), (3.20)-(3.23), thesis sec. 3.2.3.

gamma_dot_i = v_d + v_r_i + g_e_i + g_omega_i. Pure functions; neighbour estimates are predicted
between messages with gamma_hat_j = gamma_j + v_d (t - t_sent_j).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

import numpy as np


def error_correction(e: np.ndarray, psi: float, psi_t: float, grad_t: np.ndarray,
                     k_e: float) -> float:
    """g_e = -k_e sat(eta_e), eta_e = -e^T R^T R_t grad p_d^t(gamma) (3.20); sat = tanh."""
    return error_correction_xy(float(e[0]), float(e[1]), float(psi), float(psi_t),
                               float(grad_t[0]), float(grad_t[1]), k_e)


def error_correction_xy(e_x: float, e_y: float, psi: float, psi_t: float, gx: float,
                        gy: float, k_e: float) -> float:
    """(3.20) in plain floats (the controller's hot path)."""
    ct, st = math.cos(psi_t), math.sin(psi_t)
    ix, iy = ct * gx - st * gy, st * gx + ct * gy  # R_t grad p_d^t
    c, s = math.cos(psi), math.sin(psi)
    eta_e = -(e_x * (c * ix + s * iy) + e_y * (-s * ix + c * iy))
    return -k_e * math.tanh(eta_e)


def rotation_correction(p_d_t: np.ndarray, grad_t: np.ndarray, omega_t: float) -> float:
    """g_omega = -(grad p_d^t^T S(omega_t) p_d^t) / |grad p_d^t|^2 (3.22)."""
    return rotation_correction_xy(float(p_d_t[0]), float(p_d_t[1]), float(grad_t[0]),
                                  float(grad_t[1]), float(omega_t))


def rotation_correction_xy(pdx: float, pdy: float, gx: float, gy: float, omega_t: float
                           ) -> float:
    """(3.22) in plain floats: S(omega) p = omega [-p_y, p_x]."""
    return -(gx * (-omega_t * pdy) + gy * (omega_t * pdx)) / (gx * gx + gy * gy)


def predicted_gamma(gamma_j: float, t_sent: float, t: float, v_d: float) -> float:
    """gamma_hat_j^i = gamma_j + v_d (t - t_sent): neighbour estimate between messages."""
    return gamma_j + v_d * (t - t_sent)


def consensus(gamma_i: float, gamma_hats: Iterable[float], k_c: float) -> float:
    """v_r_i = -k_c sum_{j in N_i} (gamma_i - gamma_hat_j^i) (3.23)."""
    return -k_c * sum(gamma_i - g for g in gamma_hats)


def neighbour_set(me: int, topology: str | list[list[int]], present: Iterable[int]) -> set[int]:
    """N_i: every other vehicle heard from ("all"), or the ends of undirected edges with `me`."""
    present = set(present) - {me}
    if topology == "all":
        return present
    out = {b for a, b in topology if a == me} | {a for a, b in topology if b == me}
    return out & present


def path_variable_rate(v_d: float, v_r: float, g_e: float, g_omega: float) -> float:
    """gamma_dot = v_d + vartheta, vartheta = v_r + g_e + g_omega (3.4)-(3.5)."""
    return v_d + v_r + g_e + g_omega


def consensus_from_messages(me: int, gamma_i: float, t: float,
                            messages: Mapping[int, tuple[float, float]],
                            topology: str | list[list[int]], k_c: float, v_d: float) -> float:
    """(3.23) from the latest message (gamma_j, t_sent_j) of each neighbour id."""
    n_i = neighbour_set(me, topology, messages)
    hats = [predicted_gamma(g, ts, t, v_d) for j, (g, ts) in messages.items() if j in n_i]
    return consensus(gamma_i, hats, k_c)
