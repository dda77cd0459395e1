"""Issue 8 additions to the CPF outer loop (docs/cpf.md): the controllable consensus CLF, the
soft theta_max, and the squeeze test that starts an overtake."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from shoal.control.cpf import (
    CpfGains,
    NeighbourEstimate,
    closing_in,
    consensus_clf,
    cooperative_rate,
)


def nb(j: int, x_d, grad, gamma: float = 0.0, theta: float = 0.0) -> NeighbourEstimate:
    x_d = np.asarray(x_d, float)
    return NeighbourEstimate(j, x_d, np.zeros(2), gamma, theta, x_d, np.asarray(grad, float))


def test_consensus_clf_is_the_thesis_sum_less_what_vehicle_i_cannot_change() -> None:
    """Brute force over gammas: V = sum_j (g_i - g_j)^2 - sum_j (g_j - mean)^2, and its
    derivative in g_i equals that of the thesis sum (4.28)."""
    rng = np.random.default_rng(3)
    for gs in rng.uniform(-5, 5, size=(20, 4)):
        gi, others = gs[0], [nb(k, [0, 0], [1, 0], gamma=g) for k, g in enumerate(gs[1:])]
        full = sum((gi - g) ** 2 for g in gs[1:])
        spread = sum((g - np.mean(gs[1:])) ** 2 for g in gs[1:])
        assert consensus_clf(gi, others) == pytest.approx(full - spread)
        h = 1e-6
        d_ours = (consensus_clf(gi + h, others) - consensus_clf(gi - h, others)) / (2 * h)
        d_thesis = 2 * sum(gi - g for g in gs[1:])
        assert d_ours == pytest.approx(d_thesis, rel=1e-5)


def test_midpoint_vehicle_keeps_v_d_instead_of_chattering() -> None:
    """Vehicle at the mean of two kept neighbours 1.2 m either side in gamma, far away in space:
    the thesis sum gives V > 0 with zero gradient (an unsatisfiable CLF row); ours gives V = 0
    and theta = v_d exactly."""
    gains = CpfGains(v_d=2.0)
    far = [nb(1, [100, 0], [1, 0], gamma=6.2, theta=2.0), nb(2, [0, 100], [1, 0], gamma=3.8,
                                                            theta=2.0)]
    sol = cooperative_rate(5.0, np.zeros(2), np.array([1.0, 0.0]), far, gains)
    assert sol.status == "solved" and float(sol.value) == pytest.approx(2.0, abs=1e-6)


def test_theta_max_yields_to_a_barrier_that_needs_more() -> None:
    """A higher-priority virtual point 1.2 m behind on the same line comes at 5 m/s: the row
    (4.30) needs theta >= 5 - 2 (1.2 - 1) = 4.6 m/s > theta_max = 4; the barrier wins."""
    gains = CpfGains(v_d=2.0, theta_max=4.0, beta2=2.0)
    behind = nb(3, [-1.2, 0.0], [1.0, 0.0], theta=5.0)
    sol = cooperative_rate(0.0, np.zeros(2), np.array([1.0, 0.0]), [behind], gains)
    assert sol.status == "solved" and not sol.fallback
    assert float(sol.value) == pytest.approx(4.6, abs=1e-5)


def test_closing_in_from_both_sides_is_a_squeeze() -> None:
    """x_di at the origin moving along +x; j behind coming forward, k ahead coming back: a
    squeeze. Either one moving away, or out of range, is not."""
    grad = np.array([1.0, 0.0])
    behind = nb(1, [-1.5, 0.3], [1.0, 0.0], theta=2.0)
    ahead = nb(2, [1.5, 0.3], [1.0, 0.0], theta=-2.0)
    ids, squeezed = closing_in(np.zeros(2), grad, [behind, ahead], near=2.0)
    assert sorted(ids) == [1, 2] and squeezed
    leaving = nb(2, [1.5, 0.3], [1.0, 0.0], theta=2.0)
    assert closing_in(np.zeros(2), grad, [behind, leaving], near=2.0) == ([1], False)
    far = nb(2, [2.5, 0.3], [1.0, 0.0], theta=-2.0)
    assert closing_in(np.zeros(2), grad, [behind, far], near=2.0) == ([1], False)
    for pair in itertools.permutations([behind, ahead]):
        assert closing_in(np.zeros(2), grad, list(pair), near=2.0)[1]
