"""What the pair-row tests (test_cpf_shared.py, test_cpf_half.py) share: the tick, D_s, the
decay rate, and the one-tick check of the pair CBF (4.30)."""

from __future__ import annotations

import numpy as np

DT, D_S, BETA = 0.02, 1.0, 10.0
QP_EPS = 1e-7  # well above piqp's eps_abs = 1e-9 used by solve_qp


def decay_gap(x_i: np.ndarray, v_i: np.ndarray, x_j: np.ndarray, v_j: np.ndarray) -> float:
    """h(k+1) - (1 - beta dt) h(k) for two points moving at v_i, v_j over one tick: >= 0 is the
    discrete pair CBF."""
    h0 = float(np.hypot(*(x_i - x_j))) - D_S
    h1 = float(np.hypot(*(x_i + DT * v_i - x_j - DT * v_j))) - D_S
    return h1 - (1 - BETA * DT) * h0
