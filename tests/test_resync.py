"""Path-variable re-initialisation of a restarted agent (shoal/control/resync.py)."""

from types import SimpleNamespace

import numpy as np
import pytest

from shoal.control.resync import (
    closest_gamma,
    consensus_gamma,
    route_goal_index,
    separated_gamma,
)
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
    assert cpf.resync_gamma(Observation(4.0, 0.02, 200, np.zeros(3), np.zeros(2),
                                        neighbours=first), target) is None
    g = cpf.resync_gamma(Observation(4.0, 0.02, 200, np.zeros(3), np.zeros(2),
                                     neighbours=heard), target)
    assert g is not None and g != target
    d_s = cpf.gains.safety_distance
    for v in others:
        own = cpf.paths[v["id"]].point(target)
        assert np.hypot(*(cpf.path.point(g) - own)) >= d_s


def test_the_goal_headed_to_is_the_one_of_the_nearest_route_segment():
    """Against brute force: the nearest of many points sampled on each segment."""
    rng = np.random.default_rng(1)
    for _ in range(200):
        route = rng.uniform(-50, 50, size=(int(rng.integers(2, 6)), 2))
        p = rng.uniform(-60, 60, size=2)
        t = np.linspace(0.0, 1.0, 20_001)[:, None]
        ends = zip(route[:-1], route[1:], strict=True)
        gaps = [np.hypot(*(a + t * (b - a) - p).T).min() for a, b in ends]
        spacing = np.hypot(*np.diff(route, axis=0).T).max() / 20_000
        k = route_goal_index(route, p)
        assert gaps[k] <= min(gaps) + spacing / 2  # a sampled gap is off by <= spacing / 2


def test_a_restarted_vessel_resumes_its_route_instead_of_driving_back_to_goal_0():
    from agents.controller import Observation, OwnResync
    from agents.controllers import make_controller
    from shoal.scenario import load
    from tests.fleet import SCENARIOS

    scenario = load(SCENARIOS / "vessel_obstacles.toml")
    vessel = make_controller(scenario["vehicles"][0], scenario, "vehicles[0]")
    assert isinstance(vessel, OwnResync)
    goals = np.asarray(scenario["vehicles"][0]["goals"], float)
    # killed on the way from goal 0 to goal 1: it heads for goal 1, from where it is
    pose = np.array([*(0.5 * (goals[0] + goals[1]) + [1.0, 0.0]), np.pi / 2])
    assert vessel.resync_gamma(Observation(90.0, 0.1, 900, pose, np.zeros(2)), None) == 0.0
    assert vessel.goal_index == 1
    assert vessel.path.point(vessel.path.length) == pytest.approx(goals[1], abs=1e-6)
    assert np.hypot(*(vessel.path.point(0.0) - pose[:2])) <= 1.0  # p_eps, eps_x ahead


def test_a_restarted_cpf_vehicle_keeps_d_s_from_every_point_a_late_neighbour_can_be_at():
    """A neighbour heard 0.5 s ago may have moved its virtual point by theta_max |grad| per
    second since (the half rows' ball): the resync gamma keeps D_s from the whole ball."""
    from agents.controller import Neighbour, Observation

    scenario, cpf = _crossing_vehicle(1)
    others = [v for v in scenario["vehicles"] if v["id"] != 1]
    target = 0.5 * cpf.path.length
    t, age = 4.0, 0.5
    heard = {v["id"]: Neighbour(v["id"], t - age, t - age, target, 0.0, np.zeros(3),
                                np.zeros(2)) for v in others}
    g = cpf.resync_gamma(Observation(t, 0.02, 200, np.zeros(3), np.zeros(2),
                                     neighbours=heard), target)
    assert g is not None
    d_s = cpf.gains.safety_distance
    reach = (age - 0.02) * cpf.gains.theta_max  # |grad| = 1 on these lines
    for v in others:
        path_j = cpf.paths[v["id"]]
        for s in np.linspace(target - reach, target + reach, 201):  # every point j can be at
            assert np.hypot(*(cpf.path.point(g) - path_j.point(s))) >= d_s - 1e-9


def test_an_infinite_radius_leaves_no_gamma():
    path = Line(np.array([-10.0, 0.0]), np.array([10.0, 0.0]))
    assert separated_gamma(path, 10.0, [np.array([0.0, 5.0])], 1.0, path.length,
                           radii=[np.inf]) is None
