"""Robust barrier rows for one-tick-old neighbour estimates (docs/cpf.md): (4.30r) and
(4.27r) in a pure two-vehicle loop where the higher-priority neighbour's rate/command jumps by
the bound between ticks, which vehicle i cannot see until the next tick."""

from __future__ import annotations

import numpy as np
import pytest

from shoal.control.cpf import CpfGains, NeighbourEstimate, cooperative_rate, safe_pf_command

DT = 0.02
D_S = 1.0
QP_EPS = 1e-6


def head_on(gains: CpfGains, jumps: bool, ticks: int = 150) -> float:
    """Virtual points on one line, i at 0 going +x at v_d, j (higher priority, ignores i) at 3 m
    going -x; i's own rate is not bounded here (the row alone). Each tick i solves on j's
    PREVIOUS rate (lockstep); j's rate alternates by the full
    bound accel_max dt every tick (it speeds toward i whenever i cannot know it). Returns the
    minimum distance between the virtual points."""
    grad_i, grad_j = np.array([1.0, 0.0]), np.array([-1.0, 0.0])
    g_i, g_j = 0.0, 0.0
    start_j = np.array([3.0, 0.0])
    theta_j_prev = 1.0
    step = gains.accel_max * DT
    dmin = np.inf
    for k in range(ticks):
        x_di, x_dj = grad_i * g_i, start_j + grad_j * g_j
        dmin = min(dmin, float(np.hypot(*(x_di - x_dj))))
        est = NeighbourEstimate(2, x_dj, np.zeros(2), g_j, theta_j_prev, x_dj, grad_j,
                                theta_change=step if np.isfinite(step) else 0.0)
        sol = cooperative_rate(g_i, x_di, grad_i, [est], gains)  # i itself unbounded
        assert not sol.fallback
        theta_i = float(sol.value)
        theta_j = theta_j_prev + (step if k % 2 == 0 else -step) if jumps else theta_j_prev
        g_i, g_j = g_i + theta_i * DT, g_j + theta_j * DT
        theta_j_prev = theta_j
    return dmin


def test_thesis_row_on_a_stale_rate_lets_a_jumping_neighbour_inside_d_s() -> None:
    """Without the margin (thesis row 4.30 on the one-tick-old rate) the jumps of 3 m/s per tick
    push the pair inside D_s: the failure mode measured in cpf_star."""
    gains = CpfGains(safety_distance=D_S, v_d=2.0, beta2=2.0, accel_max=150.0)
    thesis = CpfGains(safety_distance=D_S, v_d=2.0, beta2=2.0)
    # same jumping neighbour, but i ignores the bound (theta_change = 0)
    assert head_on_ignoring_bound(thesis, gains.accel_max * DT) < D_S - 0.01


def head_on_ignoring_bound(gains: CpfGains, step: float, ticks: int = 150) -> float:
    grad_i, grad_j = np.array([1.0, 0.0]), np.array([-1.0, 0.0])
    g_i = g_j = 0.0
    start_j = np.array([3.0, 0.0])
    theta_j_prev, dmin = 1.0, np.inf
    for k in range(ticks):
        x_di, x_dj = grad_i * g_i, start_j + grad_j * g_j
        dmin = min(dmin, float(np.hypot(*(x_di - x_dj))))
        est = NeighbourEstimate(2, x_dj, np.zeros(2), g_j, theta_j_prev, x_dj, grad_j)
        theta_i = float(cooperative_rate(g_i, x_di, grad_i, [est], gains).value)
        theta_j = theta_j_prev + (step if k % 2 == 0 else -step)
        g_i, g_j = g_i + theta_i * DT, g_j + theta_j * DT
        theta_j_prev = theta_j
    return dmin


@pytest.mark.parametrize("accel_max", [20.0, 150.0])
def test_robust_row_keeps_d_s_when_the_neighbour_jumps_by_the_bound(accel_max: float) -> None:
    """(4.30r): with the worst case |n^T grad_j| accel_max dt in the row, the virtual points
    never come closer than D_s, whatever admissible jump j makes between ticks."""
    gains = CpfGains(safety_distance=D_S, v_d=2.0, beta2=2.0, accel_max=accel_max)
    assert head_on(gains, jumps=True) >= D_S - QP_EPS


def test_own_rate_stays_within_the_bound_also_in_the_fallback() -> None:
    """The bound vehicle i obeys is what its neighbours count on: |theta - theta_prev| <= a dt
    even when the barrier rows are incompatible (fallback)."""
    gains = CpfGains(safety_distance=D_S, beta2=2.0, accel_max=10.0)
    behind = NeighbourEstimate(1, np.array([-1.1, 0.0]), np.zeros(2), 0.0, 2.0,
                               np.array([-1.1, 0.0]), np.array([1.0, 0.0]))
    ahead = NeighbourEstimate(2, np.array([1.1, 0.0]), np.zeros(2), 0.0, 2.0,
                              np.array([1.1, 0.0]), np.array([-1.0, 0.0]))
    sol = cooperative_rate(0.0, np.zeros(2), np.array([1.0, 0.0]), [behind, ahead], gains,
                           theta_prev=2.0, dt=DT)
    assert sol.fallback
    assert abs(float(sol.value) - 2.0) <= 10.0 * DT + QP_EPS


def test_inner_robust_row_keeps_d_s_when_the_command_jumps() -> None:
    """(4.27r): vehicle j 3 m ahead on i's line, its command alternating between 0 and -3 m/s
    toward i (per-axis change u_accel_max dt = 3 m/s); i on j's previous command keeps D_s."""
    gains = CpfGains(safety_distance=D_S, beta1=2.0, u_accel_max=150.0)
    x_i, x_j = np.zeros(2), np.array([3.0, 0.0])
    u_j_prev = np.zeros(2)
    dmin = np.inf
    for k in range(150):
        dmin = min(dmin, float(np.hypot(*(x_i - x_j))))
        est = NeighbourEstimate(2, x_j.copy(), u_j_prev, 0.0, 0.0, x_j.copy(),
                                np.array([1.0, 0.0]), u_change=150.0 * DT)
        # i's virtual point far beyond j: path following alone would drive into it
        sol = safe_pf_command(x_i, np.array([10.0, 0.0]), np.array([1.0, 0.0]), 2.0, [est],
                              gains)
        u_j = np.array([-3.0, 0.0]) if k % 2 == 0 else np.zeros(2)
        x_i, x_j = x_i + sol.value * DT, x_j + u_j * DT
        u_j_prev = u_j
    assert dmin >= D_S - QP_EPS
