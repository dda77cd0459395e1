"""Shared pair rows (4.30s)/(4.27s) of shoal.control.cpf_shared (docs/cpf.md): two vehicles
decide at the same time, each on the other's previous rate or command, and the pair keeps
h(k+1) >= (1 - beta dt) h(k), checked by exact integration over one tick."""

from __future__ import annotations

import numpy as np
from cpf_pairs import BETA, D_S, DT, QP_EPS, decay_gap

from shoal.control.cpf import NeighbourEstimate
from shoal.control.cpf_shared import shared_command, shared_rate


def est(j: int, x, u, theta: float, x_d, grad) -> NeighbourEstimate:
    x, x_d = np.asarray(x, float), np.asarray(x_d, float)
    return NeighbourEstimate(j, x, np.asarray(u, float), 0.0, theta, x_d,
                             np.asarray(grad, float))


def unit(a: float) -> np.ndarray:
    return np.array([np.cos(a), np.sin(a)])


def test_two_rates_chosen_at_once_keep_the_pair_decay_bound() -> None:
    """Random virtual points on straight paths, random previous rates and random nominal
    rates (what each would like now, unknown to the other): the filtered rates, integrated
    over the tick, never let h shrink faster than (1 - beta dt), so never below 0."""
    rng = np.random.default_rng(3)
    worst = np.inf
    for _ in range(3000):
        p_i, p_j = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2)
        if np.hypot(*(p_i - p_j)) <= D_S:
            continue
        g_i, g_j = unit(rng.uniform(0, 2 * np.pi)), unit(rng.uniform(0, 2 * np.pi))
        prev_i, prev_j = rng.uniform(-4, 4, 2)
        nom_i, nom_j = rng.uniform(-8, 8, 2)
        th_i = shared_rate(nom_i, p_i, g_i, [est(2, p_j, [0, 0], prev_j, p_j, g_j)],
                           BETA, D_S, prev_i)
        th_j = shared_rate(nom_j, p_j, g_j, [est(1, p_i, [0, 0], prev_i, p_i, g_i)],
                           BETA, D_S, prev_j)
        assert not th_i.fallback and not th_j.fallback  # one pair: always feasible
        worst = min(worst, decay_gap(p_i, g_i * float(th_i.value), p_j,
                                     g_j * float(th_j.value)))
    assert worst >= -QP_EPS


def test_two_commands_chosen_at_once_keep_the_pair_decay_bound() -> None:
    rng = np.random.default_rng(4)
    worst = np.inf
    for _ in range(3000):
        x_i, x_j = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2)
        if np.hypot(*(x_i - x_j)) <= D_S:
            continue
        prev_i, prev_j = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2)
        nom_i, nom_j = rng.uniform(-6, 6, 2), rng.uniform(-6, 6, 2)
        u_i = shared_command(nom_i, x_i, [est(2, x_j, prev_j, 0.0, x_j, [1, 0])], BETA, D_S,
                             prev_i).value
        u_j = shared_command(nom_j, x_j, [est(1, x_i, prev_i, 0.0, x_i, [1, 0])], BETA, D_S,
                             prev_j).value
        worst = min(worst, decay_gap(x_i, u_i, x_j, u_j))
    assert worst >= -QP_EPS


def test_the_thesis_row_on_the_previous_rate_does_not_keep_it() -> None:
    """The same situation with the one-sided row (4.30) on j's previous rate, j speeding up
    toward i: the distance falls below D_s, which the shared rows prevent."""
    from shoal.control.cpf import CpfGains, cooperative_rate
    gains = CpfGains(safety_distance=D_S, beta2=2.0)
    g_i, g_j = np.array([1.0, 0.0]), np.array([-1.0, 0.0])
    x_i, x_j = np.zeros(2), np.array([3.0, 0.0])
    prev_j, dmin_thesis = 0.0, np.inf
    for k in range(200):
        th_i = float(cooperative_rate(0.0, x_i, g_i, [est(2, x_j, [0, 0], prev_j, x_j, g_j)],
                                      gains).value)
        th_j = 3.0 if k % 2 else 0.0  # j jumps toward i whenever i cannot know it
        x_i, x_j = x_i + DT * g_i * th_i, x_j + DT * g_j * th_j
        prev_j = th_j
        dmin_thesis = min(dmin_thesis, float(np.hypot(*(x_i - x_j))))
    assert dmin_thesis < D_S - 0.01
    x_i, x_j = np.zeros(2), np.array([3.0, 0.0])
    prev_i, prev_j, dmin = 0.0, 0.0, np.inf
    for k in range(200):
        th_i = float(shared_rate(2.0, x_i, g_i, [est(2, x_j, [0, 0], prev_j, x_j, g_j)],
                                 BETA, D_S, prev_i).value)
        th_j = float(shared_rate(3.0 if k % 2 else 0.0, x_j, g_j,
                                 [est(1, x_i, [0, 0], prev_i, x_i, g_i)], BETA, D_S,
                                 prev_j).value)
        x_i, x_j = x_i + DT * g_i * th_i, x_j + DT * g_j * th_j
        prev_i, prev_j = th_i, th_j
        dmin = min(dmin, float(np.hypot(*(x_i - x_j))))
    assert dmin >= D_S - QP_EPS


def test_a_slack_pair_leaves_the_nominal_rate_and_a_squeeze_is_reported() -> None:
    """Far apart, the row does not bind: the nominal rate is applied unchanged. Squeezed
    between two neighbours closing in from both sides with no surplus left, no rate keeps
    both rows: the least-violating one is returned as a reported fallback."""
    g = np.array([1.0, 0.0])
    far = est(2, [20.0, 0.0], [0, 0], 0.0, [20.0, 0.0], [-1.0, 0.0])
    sol = shared_rate(1.7, np.zeros(2), g, [far], BETA, D_S, 1.0)
    assert abs(float(sol.value) - 1.7) <= QP_EPS and not sol.fallback
    behind = est(1, [-1.0, 0.0], [0, 0], 2.0, [-1.0, 0.0], [1.0, 0.0])
    ahead = est(3, [1.0, 0.0], [0, 0], 2.0, [1.0, 0.0], [-1.0, 0.0])
    sol = shared_rate(0.0, np.zeros(2), g, [behind, ahead], BETA, D_S, 0.0)
    assert sol.fallback and sol.status == "infeasible"
