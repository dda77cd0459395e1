"""Cooperative MPF: consensus (3.23) on 1 Hz path-variable messages coordinates three followers."""

from __future__ import annotations

import numpy as np
import pytest
from mpf_sim import simulate

from shoal.control.cmpf import (
    consensus,
    consensus_from_messages,
    neighbour_set,
    predicted_gamma,
    rotation_correction,
)
from shoal.geometry.paths import Circle


def spread(gamma: np.ndarray) -> np.ndarray:
    return gamma.max(axis=1) - gamma.min(axis=1)


def test_consensus_coordinates_three_followers():
    coop = simulate("fosm-do", 300.0, n=3)
    alone = simulate("fosm-do", 300.0, n=3, params={"k_c": 0.0})
    late = coop.t >= 200
    assert spread(alone.gamma)[late].min() > 5.0  # without consensus they stay apart
    assert spread(coop.gamma)[late].max() < 0.5 * spread(alone.gamma)[late].min()
    assert spread(coop.gamma)[late].max() < 4.0  # the thesis' bound for CMPF
    for i in range(3):
        assert coop.series(i, "mpf_error")[late].max() < 1.0


def test_neighbour_estimate_is_predicted_between_messages():
    assert predicted_gamma(10.0, t_sent=4.0, t=6.5, v_d=1.0) == pytest.approx(12.5)
    # A neighbour that sent gamma = 10 at t = 4 is level with us at t = 6.5 if we are at 12.5.
    assert consensus_from_messages(1, 12.5, 6.5, {2: (10.0, 4.0)}, "all", 0.1, 1.0) == 0.0
    assert consensus(12.0, [10.0, 11.0], 0.1) == pytest.approx(-0.3)


def test_topology_edges_are_undirected_and_limited_to_heard_vehicles():
    edges = [[1, 2], [2, 3]]
    assert neighbour_set(2, edges, [1, 3]) == {1, 3}
    assert neighbour_set(1, edges, [2, 3]) == {2}
    assert neighbour_set(3, edges, [1]) == set()
    assert neighbour_set(1, "all", [1, 2, 3]) == {2, 3}


def test_rotation_correction_cancels_target_rotation_on_a_circle():
    # p_d^t on a circle of radius R, target turning at omega_t: g_omega = -omega_t R.
    c = Circle(np.zeros(2), 25.0, phase=0.3)
    omega_t = -0.5 / 60
    g = rotation_correction(c.point(7.0), c.tangent(7.0), omega_t)
    assert g == pytest.approx(-omega_t * 25.0)
