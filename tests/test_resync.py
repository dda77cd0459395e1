"""Path-variable re-initialisation of a restarted agent (shoal/control/resync.py)."""

from types import SimpleNamespace

import numpy as np
import pytest

from shoal.control.resync import closest_gamma, consensus_gamma
from shoal.geometry.paths import BSplinePath


def test_closest_point_of_the_own_path():
    path = BSplinePath([[0, 0], [10, 0], [20, 0], [30, 0]])
    g = closest_gamma(path, np.array([17.0, 2.0, 0.0]), path.length)
    assert path.point(g) == pytest.approx([17.0, 0.0], abs=0.05)


def test_consensus_of_the_neighbours_advanced_to_now():
    nbs = [SimpleNamespace(gamma=10.0, gamma_dot=1.0, t=8.0),
           SimpleNamespace(gamma=13.0, gamma_dot=0.5, t=9.0)]
    assert consensus_gamma(nbs, 10.0) == pytest.approx((12.0 + 13.5) / 2)
    assert consensus_gamma([], 10.0) is None
