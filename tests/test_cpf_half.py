"""Half pair rows (4.30h)/(4.27h) of shoal.control.cpf_shared (docs/cpf.md "Half pair rows"):
two vehicles decide at the same time, each on an estimate of the other's point that may be
off by up to a known radius (lost or late PathInfo), and the pair keeps h(k+1) >=
(1 - beta dt) h(k), checked by exact integration over one tick of the true points."""

from __future__ import annotations

import numpy as np
from cpf_pairs import BETA, D_S, DT, QP_EPS, decay_gap

from shoal.control.cpf import NeighbourEstimate
from shoal.control.cpf_shared import direction_error, half_command, half_rate


def est(j: int, x, x_d, grad) -> NeighbourEstimate:
    x, x_d = np.asarray(x, float), np.asarray(x_d, float)
    return NeighbourEstimate(j, x, np.zeros(2), 0.0, 0.0, x_d, np.asarray(grad, float))


def unit(a: float) -> np.ndarray:
    return np.array([np.cos(a), np.sin(a)])


def in_ball(rng: np.random.Generator, centre: np.ndarray, radius: float) -> np.ndarray:
    """A point within `radius` of `centre`, on the boundary half of the time."""
    r = radius * (1.0 if rng.random() < 0.5 else np.sqrt(rng.random()))
    return centre + r * unit(rng.uniform(0, 2 * np.pi))


def test_direction_error_is_the_largest_turn_of_the_unit_vector_over_the_ball() -> None:
    """Brute force: the largest |p / |p| - p_hat / |p_hat|| over 20,000 points of the ball
    |p - p_hat| <= r never exceeds the bound, and comes within 0.1 % of it."""
    rng = np.random.default_rng(0)
    a = rng.uniform(0, 2 * np.pi, 20000)
    for d, r in ((2.0, 0.1), (1.5, 0.9), (1.0, 0.999), (3.0, 2.0)):
        p_hat = np.array([d, 0.0])
        pts = p_hat + r * np.c_[np.cos(a), np.sin(a)]  # the boundary holds the maximum
        n = pts / np.linalg.norm(pts, axis=1)[:, None]
        worst = float(np.max(np.linalg.norm(n - p_hat / d, axis=1)))
        bound = direction_error(r, d)
        assert worst <= bound + 1e-12
        assert worst >= 0.999 * bound
    assert direction_error(1.0, 0.5) == 2.0  # the ball holds the origin: any direction
    assert direction_error(0.0, 0.5) == 0.0


def test_two_rates_on_estimates_of_any_age_keep_the_pair_decay_bound() -> None:
    """Random virtual points on straight paths; each vehicle sees the other's point off by up
    to its own radius (0 to 1 m, different on the two sides), and picks its rate from a
    random nominal one. Integrated over the tick, the true pair never shrinks faster than
    (1 - beta dt): no shared numbers, no previous rates needed; and no row set is infeasible."""
    rng = np.random.default_rng(3)
    worst, bound_rows = np.inf, 0
    for _ in range(3000):
        p_i, p_j = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2)
        if np.hypot(*(p_i - p_j)) <= D_S:
            continue
        g_i, g_j = unit(rng.uniform(0, 2 * np.pi)), unit(rng.uniform(0, 2 * np.pi))
        r_i, r_j = rng.uniform(0, 1, 2) * (rng.random(2) < 0.8)  # 0: heard on time
        seen_by_i, seen_by_j = in_ball(rng, p_j, r_i), in_ball(rng, p_i, r_j)
        nom_i, nom_j = rng.uniform(-8, 8, 2)
        th_i = half_rate(nom_i, p_i, g_i, [(est(2, seen_by_i, seen_by_i, g_j), r_i)],
                         BETA, D_S, theta_max=4.0)
        th_j = half_rate(nom_j, p_j, g_j, [(est(1, seen_by_j, seen_by_j, g_i), r_j)],
                         BETA, D_S, theta_max=4.0)
        assert not th_i.fallback and not th_j.fallback
        assert abs(float(th_i.value)) <= 4.0 + 1e-9
        bound_rows += bool(th_i.active) + bool(th_j.active)
        worst = min(worst, decay_gap(p_i, g_i * float(th_i.value), p_j,
                                     g_j * float(th_j.value)))
    assert worst >= -QP_EPS
    assert bound_rows > 100  # the rows did bind: the check is not vacuous


def test_two_commands_on_estimates_of_any_age_keep_the_pair_decay_bound() -> None:
    """The same for integrator commands (per axis within u_max), three neighbours each."""
    rng = np.random.default_rng(4)
    worst, bound_rows = np.inf, 0
    for _ in range(2000):
        x = rng.uniform(-3, 3, (4, 2))
        dist = np.linalg.norm(x[:, None] - x[None], axis=2) + np.eye(4) * 9
        if dist.min() <= D_S:
            continue
        r = rng.uniform(0, 0.8, (4, 4)) * (rng.random((4, 4)) < 0.7)
        u = np.zeros((4, 2))
        for i in range(4):
            pairs = []
            for j in range(4):
                if j != i:
                    seen = in_ball(rng, x[j], r[i, j])
                    pairs.append((est(j, seen, seen, [1, 0]), r[i, j]))
            sol = half_command(rng.uniform(-6, 6, 2), x[i], pairs, BETA, D_S, u_max=5.0)
            assert not sol.fallback
            bound_rows += bool(sol.active)
            u[i] = sol.value
        assert np.all(np.abs(u) <= 5.0 + 1e-9)
        x1 = x + DT * u
        h0 = dist - D_S
        h1 = np.linalg.norm(x1[:, None] - x1[None], axis=2) + np.eye(4) * 9 - D_S
        worst = min(worst, float(np.min(h1 - (1 - BETA * DT) * h0)))
    assert worst >= -QP_EPS
    assert bound_rows > 100


def test_a_neighbour_anywhere_near_stops_the_vehicle() -> None:
    """An estimate whose ball holds the own point (a neighbour silent for long): the only
    command that keeps the half row for every point of the ball is u = 0."""
    sol = half_command(np.array([3.0, -2.0]), np.zeros(2),
                       [(est(2, [1.5, 0.0], [1.5, 0.0], [1, 0]), 2.0)], BETA, D_S, 5.0)
    assert not sol.fallback
    assert np.allclose(sol.value, 0.0, atol=1e-6)


def test_the_rate_is_the_closest_to_the_nominal_that_keeps_every_row() -> None:
    """The rate filter solves its one-variable QP in closed form (a clipped nominal): against a
    grid of 20,001 rates, no rate that keeps every row is closer to the nominal one, even when
    the rows leave theta = 0 alone (a neighbour's ball over the own virtual point)."""
    rng = np.random.default_rng(5)
    grid = np.linspace(-4.0, 4.0, 20001)
    for _ in range(300):
        x_d, g = rng.uniform(-2, 2, 2), unit(rng.uniform(0, 2 * np.pi))
        pairs = []
        for j in range(3):
            p_j = rng.uniform(-3, 3, 2)
            pairs.append((est(j, p_j, p_j, unit(rng.uniform(0, 2 * np.pi))),
                          float(rng.uniform(0, 1.5) * (rng.random() < 0.7))))
        nom = float(rng.uniform(-6, 6))
        sol = half_rate(nom, x_d, g, pairs, BETA, D_S, theta_max=4.0)
        keep = np.ones_like(grid, bool)
        th = float(sol.value)
        for e_j, r in pairs:
            p = x_d - e_j.x_d
            d = np.hypot(*p)
            e = direction_error(r, d)
            b = -0.5 * BETA * max(0.0, d - r - D_S)
            for s in ((0.0,) if e == 0 else (-1.0, 1.0)):
                coef = (p / d) @ g + s * e
                keep &= coef * grid >= b - 1e-12
                assert coef * th >= b - 1e-12  # the filtered rate keeps the row
        best = grid[keep][np.argmin(np.abs(grid[keep] - nom))]
        assert abs(nom - th) <= abs(nom - best) + 1e-12
