"""Comparison metrics on signals whose answer is known in closed form, and on the closed loop."""

from __future__ import annotations

import numpy as np
import pytest

from shoal.results.mpf_metrics import (
    chattering,
    control_effort,
    coordination_error_max,
    disturbance_estimate_error,
    steady_error,
)

T = np.linspace(0.0, 120.0, 12001)


def test_steady_error_ignores_the_transient():
    e = np.where(T < 60, 10.0, 1.0 + 0.5 * np.sin(T))
    mean, peak = steady_error(T, e, 60.0)
    assert mean == pytest.approx(1.0, abs=0.02) and peak == pytest.approx(1.5, abs=1e-3)


def test_chattering_of_a_sine_is_four_amplitudes_per_period():
    x = 0.3 * np.sin(2 * np.pi * T / 6.0)  # 10 periods per minute
    assert chattering(T, x, 0.0) == pytest.approx(10 * 4 * 0.3, rel=1e-3)
    assert chattering(T, np.full_like(T, 2.0), 0.0) == 0.0


def test_control_effort_of_a_square_wave_around_cruise():
    u = np.column_stack([1.0 + 0.1 * np.sign(np.sin(2 * np.pi * T / 7.3)), np.zeros_like(T)])
    assert control_effort(T, u, 0.0) == pytest.approx(60 * 0.01, rel=0.02)


def test_disturbance_and_coordination_errors():
    d_hat = np.column_stack([np.full_like(T, 0.12), np.full_like(T, 0.1)])
    assert disturbance_estimate_error(T, d_hat, np.array([0.1, 0.1]), 0.0) == pytest.approx(0.02)
    g = np.column_stack([T, T + 1.0, T - 2.0])
    assert coordination_error_max(T, g, 10.0) == pytest.approx(3.0)

