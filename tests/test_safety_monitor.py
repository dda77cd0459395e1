"""The world's exact safety check (simworld/safety.py) and obstacle perception."""

import numpy as np
import pytest
from fleet import SCENARIOS

from shoal import scenario as sc
from shoal.errors import ScenarioError
from simworld.perception import detect_obstacles, obstacles_from_scenario
from simworld.safety import SafetyMonitor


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


def test_broad_phase_skips_far_pairs_without_changing_any_result():
    """Brute-force reference: the same random walk checked with every exact call made."""
    scen = sc.load(SCENARIOS / "road_3way_6.toml")
    fast, slow = SafetyMonitor(scen), SafetyMonitor(scen)
    slow._far = lambda kind, h_bound, c_bound: False  # no broad phase
    rng = np.random.default_rng(5)
    poses = np.array([v["start"] for v in scen["vehicles"]], float)
    for k in range(60):
        poses[:, :2] += rng.normal(0.0, 0.8, (len(poses), 2))
        poses[:, :2] += 0.15 * (np.array([0.0, 0.0]) - poses[:, :2])  # drift to the junction
        poses[:, 2] += rng.normal(0.0, 0.3, len(poses))
        fast.check(0.1 * k, poses)
        slow.check(0.1 * k, poses)
    a, b = fast.summary(), slow.summary()
    assert a["broad_phase_skipped"] > 0
    for key in ("violations", "violation_steps", "min_clearance_m", "min_clearance_by_class",
                "barrier_min", "events"):
        assert a[key] == b[key], key
