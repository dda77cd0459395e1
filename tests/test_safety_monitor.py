"""The world's exact safety check (simworld/safety.py) and obstacle perception."""

import numpy as np
import pytest

from shoal import scenario as sc
from shoal.errors import ScenarioError
from shoal.geometry.ellipse import Ellipse, box_corners, clearance, overlap, pair_barrier
from shoal.geometry.lanes import lane_barrier
from simworld.perception import detect_obstacles, obstacles_from_scenario
from simworld.safety import SafetyMonitor, pair_bounds, scaling


def _scenario(**extra):
    data = {"safety": {"body_axes": [2.0, 1.0]},
            "vehicles": [{"id": 1, "start": [0.0, 0.0, 0.0]}, {"id": 2, "start": [10.0, 0.0]}]}
    data.update(extra)
    return sc.resolve(data, "t")


def test_monitor_detects_a_known_overlap_exactly_and_counts_it_once():
    mon = SafetyMonitor(_scenario())
    mon.check(0.0, np.array([[0.0, 0.0, 0.0], [4.05, 0.0, 0.0]]))  # tips 0.05 m apart
    assert mon.summary()["violations"] == 0
    mon.check(0.1, np.array([[0.0, 0.0, 0.0], [3.95, 0.0, 0.0]]))  # tips overlap by 0.05 m
    mon.check(0.2, np.array([[0.0, 0.0, 0.0], [3.95, 0.0, 0.0]]))  # same episode
    s = mon.summary()
    assert s["violations"] == 1 and s["violation_steps"] == 2
    assert s["events"] == [{"t": 0.1, "kind": "vehicle", "a": 1, "b": 2}]
    assert s["min_clearance_m"] == pytest.approx(-0.05, abs=1e-6)
    assert s["barrier_min"]["vehicle"] < 0
    assert s["barrier_min"]["lane"] is None and s["barrier_min"]["obstacle"] is None


def test_monitor_clearance_of_separated_ellipses():
    mon = SafetyMonitor(_scenario())
    mon.check(0.0, np.array([[0.0, 0.0, 0.0], [0.0, 5.0, 0.0]]))  # b = 1: gap 5 - 2 = 3 m
    mon.check(0.1, np.array([[0.0, 0.0, 0.0], [6.0, 0.0, np.pi / 2]]))  # gap 6 - 2 - 1 = 3 m
    mon.check(0.2, np.array([[0.0, 0.0, 0.0], [0.0, 3.5, np.pi / 2]]))  # gap 3.5 - 1 - 2 = 0.5
    s = mon.summary()
    assert s["violations"] == 0
    assert s["min_clearance_m"] == pytest.approx(0.5, abs=1e-6)


def test_monitor_checks_obstacles_and_lanes():
    scen = _scenario(obstacles=[{"id": 7, "center": [0.0, 20.0], "length": 6.0, "width": 2.0}],
                     lanes=[{"id": 3, "degree": 1, "control_points": [[-50, -3], [50, -3]]}])
    mon = SafetyMonitor(scen)
    obst = np.array([[0.0, 20.0, 0.0]])
    mon.check(0.0, np.array([[0.0, 0.0, 0.0], [30.0, 0.0, 0.0]]), obst)
    s = mon.summary()
    assert s["violations"] == 0
    assert s["min_clearance_by_class"]["lane"] == pytest.approx(2.0, abs=1e-6)  # y=-3 vs b=1
    mon.check(0.1, np.array([[0.0, -2.5, 0.0], [0.0, 16.0, np.pi / 2]]), obst)
    kinds = {e["kind"] for e in mon.summary()["events"]}
    assert kinds == {"lane", "obstacle"}


def test_perception_reports_corners_within_range_only():
    corners = detect_obstacles(np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0]]),
                               np.array([[20.0, 0.0, 0.0]]), np.array([[4.0, 2.0]]), [5], 19.0)
    assert set(corners[0]) == {5} and corners[1] == {}
    assert np.allclose(np.sort(corners[0][5][:, 0]), [18, 18, 22, 22])


def test_bad_obstacle_table_names_the_key():
    with pytest.raises(ScenarioError, match=r"obstacles\[0\]\.length"):
        obstacles_from_scenario({"obstacles": [{"center": [0, 0], "length": -1, "width": 1}]})
    with pytest.raises(ScenarioError, match=r"obstacles\[0\]\.colour"):
        obstacles_from_scenario({"obstacles": [{"center": [0, 0], "length": 1, "width": 1,
                                                "colour": "red"}]})


def _random_fleet(rng, n, lanes, obstacles):
    xs = np.linspace(-40, 40, 11)
    data = {"safety": {"body_axes": [2.0, 1.2]},
            "vehicles": [{"id": i + 1, "start": [0.0, 0.0, 0.0]} for i in range(n)]}
    if lanes:  # three winding lane limits of 11 control points
        data["lanes"] = [{"id": k + 1, "control_points": np.c_[xs, y0 + rng.normal(0, 1.5, 11)]
                          .tolist()} for k, y0 in enumerate([-8.0, 0.0, 8.0])]
    data["obstacles"] = [{"id": 10 + k, "center": rng.uniform(-30, 30, 2).tolist(),
                          "length": 6.0, "width": 2.0, "heading": float(rng.uniform(-3, 3))}
                         for k in range(obstacles)]
    return sc.resolve(data, "t")


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_broad_phase_reports_what_the_brute_force_reports(seed):
    """Random fleets (vehicles, 3 lanes, obstacles) wander together: the broad phase skips most
    pairs, and violations, events and every minimum equal the brute force's (every exact call
    on every pair, every step)."""
    rng = np.random.default_rng(seed)
    kinds = set()
    for n, lanes, n_obst in ((7, True, 2), (4, False, 0), (3, True, 0)):
        scen = _random_fleet(rng, n, lanes, n_obst)
        fast, brute = SafetyMonitor(scen), SafetyMonitor(scen, broad_phase=False)
        poses = np.c_[rng.uniform(-30, 30, (n, 2)), rng.uniform(-3, 3, n)]
        vel = rng.normal(0, 1, (n, 2))
        obst = np.array([[*o["center"], o["heading"]] for o in scen["obstacles"]]) \
            if n_obst else None
        for k in range(80):
            vel += rng.normal(0, 0.3, (n, 2)) - 0.01 * poses[:, :2]  # drift to the centre
            poses[:, :2] += 0.5 * vel
            poses[:, 2] += rng.normal(0, 0.2, n)
            fast.check(0.1 * k, poses, obst)
            brute.check(0.1 * k, poses, obst)
        a, b = fast.summary(), brute.summary()
        kinds |= {e["kind"] for e in a["events"]}
        assert a["broad_phase_skipped"] > a["exact_calls"]
        for key in ("violations", "violation_steps", "min_clearance_m", "min_clearance_by_class",
                    "barrier_min", "events"):
            assert a[key] == b[key], key
    assert kinds == {"vehicle", "lane", "obstacle"}  # the comparison covers every overlap


def test_broad_phase_bounds_are_lower_bounds_of_the_exact_values():
    """The bounds the broad phase skips on: below the exact barrier and clearance of random
    ellipse pairs and vehicle-lane pairs, and a positive pair clearance bound means apart."""
    rng = np.random.default_rng(4)
    m = 400
    c1, c2 = rng.uniform(-6, 6, (m, 2)), rng.uniform(-6, 6, (m, 2))
    ax1, ax2 = rng.uniform(0.3, 3, (m, 2)), rng.uniform(0.3, 3, (m, 2))
    p1, p2 = rng.uniform(-4, 4, m), rng.uniform(-4, 4, m)
    hb, cb = pair_bounds(c1, scaling(p1, ax1), ax1, c2, scaling(p2, ax2), ax2)
    for k in range(m):
        e1, e2 = Ellipse.make(c1[k], ax1[k], p1[k]), Ellipse.make(c2[k], ax2[k], p2[k])
        h = min(pair_barrier(np.r_[c1[k], p1[k]], ax1[k], np.r_[c2[k], p2[k]], ax2[k]).h,
                pair_barrier(np.r_[c2[k], p2[k]], ax2[k], np.r_[c1[k], p1[k]], ax1[k]).h)
        assert hb[k] <= h + 1e-12
        assert cb[k] <= clearance(e1, e2) + 1e-9
        if cb[k] > 0:
            assert not overlap(e1, e2) and not overlap(e2, e1)
    scen = _random_fleet(rng, 30, True, 0)
    mon = SafetyMonitor(scen)
    poses = np.c_[rng.uniform(-40, 40, 30), rng.uniform(-12, 12, 30), rng.uniform(-3, 3, 30)]
    mon.check(0.0, poses)
    lane_h = mon.lane_bounds(poses[:, :2], scaling(poses[:, 2], mon.axes))
    for v in range(30):
        for k, curve in enumerate(mon.lanes.values()):
            exact = lane_barrier(curve, poses[v], mon.axes[v]).h
            assert lane_h[v, k] <= exact + 1e-12


def test_perception_matches_a_per_vehicle_loop():
    rng = np.random.default_rng(2)
    vehicles = np.c_[rng.uniform(-50, 50, (20, 2)), rng.uniform(-3, 3, 20)]
    obst = np.c_[rng.uniform(-50, 50, (15, 2)), rng.uniform(-3, 3, 15)]
    sizes = rng.uniform(1, 8, (15, 2))
    ids = list(range(100, 115))
    seen = detect_obstacles(vehicles, obst, sizes, ids, 25.0)
    for pose, det in zip(vehicles, seen, strict=True):
        want = {}
        for oid, p, s in zip(ids, obst, sizes, strict=True):
            corners = box_corners(p[:2], s[0], s[1], p[2])
            pts = np.vstack([corners, corners.mean(axis=0)])
            if np.min(np.linalg.norm(pts - pose[:2], axis=1)) <= 25.0:
                want[oid] = corners
        assert det.keys() == want.keys()
        for oid in want:
            assert np.allclose(det[oid], want[oid], atol=1e-12)
