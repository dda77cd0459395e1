"""Stale-information inflation of neighbour safety sets (shoal/control/stale.py)."""

import numpy as np
import pytest

from shoal.control.stale import inflated_distance, reach_radius, reachable_disc


def test_fresh_message_keeps_the_nominal_distance():
    assert inflated_distance(1.0, 0.0, 1.7) == 1.0


def test_distance_grows_by_what_the_neighbour_can_cover():
    assert inflated_distance(1.0, 2.0, 1.5) == pytest.approx(1.0 + 3.0)
    assert reach_radius(2.0, 1.5, horizon=0.1) == pytest.approx(1.5 * 2.1)


def test_every_body_point_the_neighbour_can_reach_is_inside_the_disc():
    axes, age, v_max = np.array([2.0, 1.2]), 0.5, 1.6  # reach 0.8 m
    radius = reachable_disc(axes, age, v_max)
    rng = np.random.default_rng(1)
    n = 20000  # brute force: random moves within the reach, any heading, every body point
    th, psi = rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 2 * np.pi, n)
    move = rng.uniform(0, 1, n) ** 0.5 * v_max * age
    ang = rng.uniform(0, 2 * np.pi, n)
    body = np.c_[axes[0] * np.cos(th), axes[1] * np.sin(th)] * rng.uniform(0, 1, (n, 1))
    rotated = np.c_[np.cos(psi) * body[:, 0] - np.sin(psi) * body[:, 1],
                    np.sin(psi) * body[:, 0] + np.cos(psi) * body[:, 1]]
    pts = rotated + move[:, None] * np.c_[np.cos(ang), np.sin(ang)]
    dist = np.hypot(pts[:, 0], pts[:, 1])
    assert dist.max() <= radius
    assert dist.max() > radius - 0.05  # and the disc is not needlessly large


def test_bad_input_is_an_error():
    with pytest.raises(ValueError):
        reach_radius(float("nan"), 1.0)
