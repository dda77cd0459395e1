"""Stale-information inflation of neighbour safety sets (shoal/control/stale.py)."""

import numpy as np
import pytest

from shoal.control.stale import inflated_distance, reach_radius, reachable_disc, reachable_ellipse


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


@pytest.mark.parametrize("age", [0.02, 0.1, 0.3, 1.0])
def test_every_pose_the_neighbour_can_reach_is_inside_the_grown_ellipse(age):
    axes, v_max, omega_max = np.array([2.1, 1.3]), 6.0, 2.0
    grown = reachable_ellipse(axes, age, v_max, omega_max)
    rng = np.random.default_rng(2)
    n = 40000  # brute force: any move within the reach, any turn within omega_max age
    th = rng.uniform(0, 2 * np.pi, n)
    turn = rng.uniform(-1, 1, n) * omega_max * age
    move = np.sqrt(rng.uniform(0, 1, n)) * v_max * age
    ang = rng.uniform(0, 2 * np.pi, n)
    body = np.c_[axes[0] * np.cos(th), axes[1] * np.sin(th)]
    pts = np.c_[np.cos(turn) * body[:, 0] - np.sin(turn) * body[:, 1],
                np.sin(turn) * body[:, 0] + np.cos(turn) * body[:, 1]]
    pts += move[:, None] * np.c_[np.cos(ang), np.sin(ang)]
    inside = (pts[:, 0] / grown[0]) ** 2 + (pts[:, 1] / grown[1]) ** 2
    assert inside.max() <= 1.0 + 1e-12
    assert grown.min() <= axes.max() + v_max * age + 1e-12  # never wider than the disc


def test_a_short_silence_grows_the_ellipse_less_than_the_any_heading_disc():
    grown = reachable_ellipse([2.1, 1.3], 0.04, 6.0, 2.0)
    assert grown[1] < reachable_disc([2.1, 1.3], 0.04, 6.0)  # narrower sideways
