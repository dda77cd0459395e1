"""Safety filter (4.5), CLF-CBF QP (4.23) and their controllers in small in-test loops."""

from pathlib import Path

import numpy as np
import pytest

from agents.controller import Neighbour, Observation
from agents.controllers import make_controller
from shoal import scenario as sc
from shoal.control.cbf import BarrierRow, clf_cbf_qp, obstacle_rows, safety_filter
from shoal.geometry.ellipse import Ellipse
from simworld.perception import detect_from_scenario, obstacles_from_scenario
from simworld.safety import SafetyMonitor

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
U_MIN, U_MAX = np.array([-1.0, -1.0]), np.array([2.0, 1.0])


def _unicycle(x, u, dt, substeps=5):
    for _ in range(substeps):
        x = x + dt / substeps * np.array([u[0] * np.cos(x[2]), u[0] * np.sin(x[2]), u[1]])
    return x


def test_filter_bypasses_when_every_barrier_is_inactive():
    obstacle = {3: Ellipse.make([50.0, 0.0], [3.0, 2.0], 0.0)}
    rows = obstacle_rows(np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.0]), obstacle, 1.0)
    u_pf = np.array([1.2, 0.3])
    out = safety_filter(u_pf, rows, U_MIN, U_MAX)
    assert out.status == "bypass" and np.array_equal(out.u, u_pf)


def test_filter_returns_the_closest_safe_command_when_a_barrier_is_active():
    """Heading at the ellipse at full speed: the row a.u + b >= 0 holds with equality."""
    obstacle = {3: Ellipse.make([4.0, 0.0], [2.0, 1.0], 0.0)}
    pose, eps = np.array([0.0, 0.1, 0.0]), np.array([1.0, 0.0])
    rows = obstacle_rows(pose, eps, obstacle, 1.0)
    u_pf = np.array([2.0, 0.0])
    out = safety_filter(u_pf, rows, U_MIN, U_MAX)
    a, b = rows[0].a, rows[0].b
    assert out.status == "solved" and out.active == [0]
    assert a @ out.u + b == pytest.approx(0.0, abs=1e-7)
    # single active row: closed form u* = u_pf + max(0, -(a u_pf + b)) a / |a|^2
    assert np.allclose(out.u, u_pf - (a @ u_pf + b) * a / (a @ a), atol=1e-6)


def test_forced_infeasible_filter_stops_instead_of_softening_obstacle_rows():
    # two rows demand v >= 3 and v <= -2 with |v| <= 2: no command satisfies both
    rows = [BarrierRow(np.array([1.0, 0.0]), -3.0, -0.5, 1, "obstacle"),
            BarrierRow(np.array([-1.0, 0.0]), -2.0, -0.2, 2, "obstacle")]
    out = safety_filter(np.array([1.0, 0.0]), rows, U_MIN, U_MAX)
    assert out.status == "fallback" and out.qp_status == "infeasible"
    # obstacle rows are never softened: the vehicle stops (a static set stays where it is)
    assert out.fallback == "stop" and np.allclose(out.u, np.clip(np.zeros(2), U_MIN, U_MAX))


def test_a_stopped_vehicle_satisfies_a_lane_row_with_its_derived_margin_at_h_0():
    # the lane row's margin is scaled by the command gauge: u = 0 needs no margin, so the
    # QP stays feasible down to h = 0, and a moving command pays the full margin at rho = 1
    row = BarrierRow(np.array([0.0, 0.0]), 0.0, 0.0, 1, "lane", g=5.0 * 0.137)
    out = clf_cbf_qp((np.array([-1.0, 0.0]), -10.0), [row], 100.0, U_MIN, U_MAX)
    assert out.status == "solved" and np.allclose(out.u, 0.0, atol=1e-6)
    row = BarrierRow(np.array([0.1, 0.0]), 0.0, 0.0, 1, "lane", g=5.0 * 0.137)
    out = clf_cbf_qp((np.array([-1.0, 0.0]), -10.0), [row], 100.0, U_MIN, U_MAX)
    v_bar = max(-U_MIN[0], U_MAX[0])
    assert out.status == "solved" and 0.1 * out.u[0] >= 5.0 * 0.137 * abs(out.u[0]) / v_bar \
        - 1e-6  # a . u >= g rho(u): here only u = 0 (0.1 < g / v_bar)



def test_forced_infeasible_clf_cbf_qp_falls_back_and_reports():
    rows = [BarrierRow(np.array([1.0, 0.0]), -5.0, -1.0, 4, "vehicle")]  # needs v >= 5 > v_max
    clf = (np.array([1.0, 0.0]), -1.0)
    out = clf_cbf_qp(clf, rows, 1.0, U_MIN, U_MAX)
    assert out.status == "fallback" and np.all(np.isfinite(out.u))
    assert out.u[0] == pytest.approx(U_MAX[0], abs=1e-4)  # the least violating speed


def test_safety_filter_alone_keeps_the_vessel_out_with_the_planner_off():
    scen = sc.load(SCENARIOS / "vessel_obstacles.toml",
                   ["controller.planner=false", "vehicles.0.goals=[[120.0, 0.0]]"])
    vehicle = scen["vehicles"][0]
    ctrl = make_controller(vehicle, scen, "vehicles[0]")
    obstacles = obstacles_from_scenario(scen)
    monitor = SafetyMonitor(scen)
    x, dt, t, h_min = np.array(vehicle["start"]), 0.1, 0.0, np.inf
    obst_poses = np.array([[*o.center, o.heading] for o in obstacles])
    while t < 120.0 and ctrl.goal_index < 1:
        det = detect_from_scenario(obstacles, x[None], t, scen["safety"]["sensor_range"])[0]
        out = ctrl.step(Observation(t=t, dt=dt, tick=0, pose=x, vel=np.zeros(2),
                                    obstacles=det))
        h_min = min(h_min, out.values.get("barrier_min_obstacle", np.inf))
        x = _unicycle(x, out.u, dt)
        t += dt
        monitor.check(t, x[None], obst_poses)
    summary = monitor.summary()
    assert ctrl.goal_index == 1  # went round the obstacle on its own and reached the goal
    assert ctrl.replans == 0  # the straight path was never changed
    assert h_min >= -1e-6  # the filter's own barrier (4.3)
    assert summary["violations"] == 0 and summary["min_clearance_m"] > 0


def test_clf_cbf_keeps_two_crossing_vehicles_apart():
    scen = sc.load(SCENARIOS / "road_3way.toml")
    vs = scen["vehicles"]
    ctrls = [make_controller(v, scen, f"vehicles[{i}]") for i, v in enumerate(vs)]
    monitor = SafetyMonitor(scen)
    xs = [np.array(v["start"]) for v in vs]
    us = [np.zeros(2) for _ in vs]
    dt = 1.0 / scen["run"]["control_rate"]
    vehicle_active = 0
    for k in range(int(scen["run"]["duration"] / dt)):
        t = k * dt
        outs = []
        for i, c in enumerate(ctrls):
            nbs = {vs[j]["id"]: Neighbour(vs[j]["id"], t, t, 0.0, 0.0, xs[j], us[j])
                   for j in range(len(vs)) if j != i}
            outs.append(c.step(Observation(t=t, dt=dt, tick=k, pose=xs[i], vel=us[i],
                                           neighbours=nbs)))
        vehicle_active += sum(bool(o.qp.active) for o in outs)
        us = [o.u for o in outs]
        for o in outs:
            assert np.all(np.isfinite(o.u))
            assert np.all(o.u >= [-1.0, -6.28] - np.array(1e-9))
            assert np.all(o.u <= [10.0, 6.28] + np.array(1e-9))
        xs = [_unicycle(x, u, dt, 2) for x, u in zip(xs, us, strict=True)]
        monitor.check(t + dt, np.array(xs))
    s = monitor.summary()
    assert vehicle_active > 0  # the pair barrier actually acted
    assert s["barrier_min"]["vehicle"] >= -1e-6 and s["barrier_min"]["lane"] >= -1e-6
    assert s["violations"] == 0
    assert all(c.gamma > 0.9 * c.path.length for c in ctrls)  # both got through
