"""Stale-information inflation of neighbour safety sets (shoal/control/stale.py)."""

import numpy as np
import pytest

from shoal.control.stale import inflated_axes, inflated_distance, reach_radius


def test_fresh_message_keeps_the_nominal_distance():
    assert inflated_distance(1.0, 0.0, 1.7) == 1.0


def test_distance_grows_by_what_the_neighbour_can_cover():
    assert inflated_distance(1.0, 2.0, 1.5) == pytest.approx(1.0 + 3.0)
    assert reach_radius(2.0, 1.5, horizon=0.1) == pytest.approx(1.5 * 2.1)


def test_every_reachable_point_of_a_grown_ellipse_is_inside_it():
    axes, r = np.array([2.0, 1.2]), 0.8
    grown = inflated_axes(axes, 0.5, 1.6)  # r = 0.8
    rng = np.random.default_rng(1)
    th = rng.uniform(0, 2 * np.pi, 2000)
    boundary = np.c_[axes[0] * np.cos(th), axes[1] * np.sin(th)]
    phi = rng.uniform(0, 2 * np.pi, 2000)
    pts = boundary + r * np.c_[np.cos(phi), np.sin(phi)]
    inside = (pts[:, 0] / grown[0]) ** 2 + (pts[:, 1] / grown[1]) ** 2
    assert inside.max() <= 1.0 + 1e-12


def test_bad_input_is_an_error():
    with pytest.raises(ValueError):
        reach_radius(float("nan"), 1.0)
