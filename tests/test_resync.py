"""Path-variable re-initialisation of a restarted agent (shoal/control/resync.py)."""

from types import SimpleNamespace

import numpy as np
import pytest

from shoal.control.resync import closest_gamma, consensus_gamma, separated_gamma
from shoal.geometry.paths import BSplinePath, Line


def test_closest_point_of_the_own_path():
    path = BSplinePath([[0, 0], [10, 0], [20, 0], [30, 0]])
    g = closest_gamma(path, np.array([17.0, 2.0, 0.0]), path.length)
    assert path.point(g) == pytest.approx([17.0, 0.0], abs=0.05)


def test_consensus_of_the_neighbours_advanced_to_now():
    nbs = [SimpleNamespace(gamma=10.0, gamma_dot=1.0, t=8.0),
           SimpleNamespace(gamma=13.0, gamma_dot=0.5, t=9.0)]
    assert consensus_gamma(nbs, 10.0) == pytest.approx((12.0 + 13.5) / 2)
    assert consensus_gamma([], 10.0) is None


def test_a_restarted_cpf_vehicle_takes_the_nearest_gamma_that_keeps_d_s_from_every_neighbour():
    """At a crossing the consensus gamma puts every virtual point at the crossing; the restarted
    vehicle's gamma is the nearest one to it whose virtual point keeps D_s from all of its
    neighbours' (brute force: a fine scan of the path)."""
    path = Line(np.array([-10.0, 0.0]), np.array([10.0, 0.0]))  # gamma = arc length from (-10, 0)
    rng = np.random.default_rng(0)
    for _ in range(50):
        others = [rng.uniform([-6, -1.5], [6, 1.5]) for _ in range(rng.integers(1, 4))]
        target = float(rng.uniform(2.0, 18.0))
        g = separated_gamma(path, target, others, 1.0, path.length)
        scan = np.linspace(0.0, path.length, 200_001)
        pts = path.start + scan[:, None] / path.length * (path.end - path.start)
        ok = np.min([np.hypot(*(pts - x).T) for x in others], axis=0) >= 1.0
        best = scan[ok][np.argmin(np.abs(scan[ok] - target))]
        assert g is not None
        assert min(np.hypot(*(path.point(g) - x)) for x in others) >= 1.0
        assert abs(g - target) <= abs(best - target) + 1e-2  # the grid's spacing
    assert separated_gamma(path, 10.0, [], 1.0, path.length) == 10.0  # nobody near: the target
    free = separated_gamma(path, 10.0, [np.array([0.0, 5.0])], 1.0, path.length)
    assert free == 10.0  # a far neighbour does not move it
    assert separated_gamma(path, 10.0, [np.array([0.0, 0.0])], 1.0, path.length) \
        == pytest.approx(9.0, abs=1e-2)  # the crossing point (gamma 10) is taken: 1 m back


def _crossing_vehicle(vid: int):
    from agents.controllers import make_controller
    from shoal.scenario import load
    from tests.fleet import SCENARIOS

    scenario = load(SCENARIOS / "cpf_crossing.toml")
    i = [v["id"] for v in scenario["vehicles"]].index(vid)
    return scenario, make_controller(scenario["vehicles"][i], scenario, f"vehicles[{i}]")


def test_a_restarted_cpf_vehicle_waits_for_every_vehicle_then_keeps_d_s_from_their_points():
    from agents.controller import Neighbour, Observation

    scenario, cpf = _crossing_vehicle(1)
    others = [v for v in scenario["vehicles"] if v["id"] != 1]
    # every neighbour reports the same gamma as the consensus: all virtual points at the crossing
    target = 0.5 * cpf.path.length
    heard = {v["id"]: Neighbour(v["id"], 4.0, 4.0, target, 0.0, np.zeros(3), np.zeros(2))
             for v in others}
    first = dict(list(heard.items())[:1])
    assert cpf.separated_resync(target, Observation(4.0, 0.02, 200, np.zeros(3), np.zeros(2),
                                                    neighbours=first)) is None
    g = cpf.separated_resync(target, Observation(4.0, 0.02, 200, np.zeros(3), np.zeros(2),
                                                 neighbours=heard))
    assert g is not None and g != target
    d_s = cpf.gains.safety_distance
    for v in others:
        own = cpf.paths[v["id"]].point(target)
        assert np.hypot(*(cpf.path.point(g) - own)) >= d_s
