"""Barriers with stale neighbour information (docs/faults.md "Stale information"): the rows of
clf_cbf and cpf toward a neighbour heard too long ago, and the lane-keeping fallback."""

from pathlib import Path

import numpy as np

from agents.controller import Neighbour, Observation
from agents.controllers import make_controller
from shoal import scenario as sc
from shoal.control.cbf import BarrierRow, least_violating, stale_vehicle_rows
from shoal.control.cpf import CpfGains, NeighbourEstimate, safe_pf_command
from shoal.control.stale import reachable_ellipse
from simworld.safety import SafetyMonitor

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
AXES = np.array([2.1, 1.3])


def _unicycle(x, u, dt, substeps=4):
    for _ in range(substeps):
        x = x + dt / substeps * np.array([u[0] * np.cos(x[2]), u[0] * np.sin(x[2]), u[1]])
    return x


def test_a_vehicle_swallowed_by_a_grown_set_reads_a_negative_barrier():
    pose = np.array([0.0, 0.0, 0.0])
    near = {2: (np.array([1.0, 0.0, 0.0]), np.full(2, 8.0))}
    far = {2: (np.array([30.0, 0.0, 0.0]), np.full(2, 8.0))}
    assert stale_vehicle_rows(pose, AXES, near, 1.0)[0].h < 0
    assert stale_vehicle_rows(pose, AXES, far, 1.0)[0].h > 0


def test_a_longer_silence_asks_more_of_the_vehicle():
    pose = np.array([0.0, 0.0, 0.0])
    short = stale_vehicle_rows(pose, AXES, {2: (np.array([12.0, 0.0, 0.0]),
                                                reachable_ellipse(AXES, 0.05, 6.0, 3.0))}, 1.0)
    long = stale_vehicle_rows(pose, AXES, {2: (np.array([12.0, 0.0, 0.0]),
                                               reachable_ellipse(AXES, 0.5, 6.0, 3.0))}, 1.0)
    assert long[0].h < short[0].h and long[0].b < short[0].b
    assert short[0].a[0] < 0  # driving toward the neighbour lowers h


def test_the_fallback_keeps_a_lane_row_when_only_the_vehicle_row_is_hopeless():
    # the vehicle row can only be helped by driving forward fast, which the lane forbids
    vehicle = BarrierRow(np.array([1.0, 0.0]), -50.0, -3.0, 2, "vehicle")
    lane = BarrierRow(np.array([-1.0, 0.0]), 0.5, 0.1, 1, "lane")
    u, which = least_violating([vehicle, lane], np.array([-1.0, -1.0]), np.array([10.0, 1.0]))
    assert which == "hard_rows" and lane.a @ u + lane.b >= -1e-6  # the lane row holds
    assert u[0] > 0.4  # and the vehicle row is helped as far as the lane allows


def test_the_fallback_stops_rather_than_soften_a_lane_row_no_command_keeps():
    vehicle = BarrierRow(np.array([1.0, 0.0]), -50.0, -3.0, 2, "vehicle")
    lane = BarrierRow(np.array([0.0, 0.0]), -0.5, -0.1, 1, "lane")  # already over the lane
    u, which = least_violating([vehicle, lane], np.array([-1.0, -1.0]), np.array([10.0, 1.0]))
    assert which == "stop" and np.allclose(u, 0.0)  # nothing moves relative to the lane


def _road_run(stale_after: float | None, silent: tuple[float, float],
              both: bool = False) -> dict:
    """road_3way's two vehicles in-process; vehicle 1 hears nothing from vehicle 2 during
    `silent` (t0, t1) (and vehicle 2 nothing from 1 if `both`); returns the monitor summary."""
    scen = sc.load(SCENARIOS / "road_3way.toml")
    if stale_after is not None:
        scen["controller"]["stale_after"] = stale_after
    vs = scen["vehicles"]
    ctrls = [make_controller(v, scen, f"vehicles[{i}]") for i, v in enumerate(vs)]
    monitor = SafetyMonitor(scen)
    dt = 1.0 / scen["run"]["control_rate"]
    xs = [np.array(v["start"], float) for v in vs]
    us = [np.zeros(2) for _ in vs]
    last = [Neighbour(v["id"], 0.0, 0.0, 0.0, 0.0, xs[i], us[i]) for i, v in enumerate(vs)]
    stale_seen = 0
    for k in range(int(scen["run"]["duration"] / dt)):
        t = k * dt
        outs = []
        for i, c in enumerate(ctrls):
            j = 1 - i
            nbs = {vs[j]["id"]: last[j]}
            outs.append(c.step(Observation(t=t, dt=dt, tick=k, pose=xs[i], vel=us[i],
                                           neighbours=nbs)))
        stale_seen += int(outs[0].values.get("neighbours_stale", 0))
        us = [o.u for o in outs]
        for i, v in enumerate(vs):  # PathInfo of this tick, usable from the next one
            if not ((i == 1 or both) and silent[0] <= t < silent[1]):
                last[i] = Neighbour(v["id"], t, t + dt, 0.0, 0.0, xs[i], us[i])
        xs = [_unicycle(x, u, dt) for x, u in zip(xs, us, strict=True)]
        monitor.check(t + dt, np.array(xs))
    return {**monitor.summary(), "stale_steps": stale_seen,
            "through": all(c.gamma > 0.9 * c.path.length for c in ctrls)}


SILENCES = [(2.0, 6.0), (3.0, 7.0), (5.0, 9.0)]  # s: both vehicles silent through the junction


def test_vehicles_silent_to_each_other_at_the_junction_do_not_collide():
    runs = [_road_run(None, w, both=True) for w in SILENCES]
    assert all(s["stale_steps"] > 0 for s in runs)  # the stale rows were used
    assert [s["violations"] for s in runs] == [0] * len(SILENCES)
    assert all(s["min_clearance_m"] > 0 and s["through"] for s in runs)


def test_dead_reckoning_alone_through_the_same_silences_collides():
    """What the stale rows prevent: the nominal rows on dead-reckoned poses (stale_after huge)."""
    runs = [_road_run(1e9, w, both=True) for w in SILENCES]
    assert sum(s["violations"] > 0 for s in runs) >= 1


def test_a_neighbour_silent_to_one_vehicle_only_is_avoided_too():
    s = _road_run(None, (3.0, 7.0))
    assert s["stale_steps"] > 0 and s["violations"] == 0 and s["through"]


def test_stale_cpf_neighbour_gets_a_one_sided_row_with_its_reach():
    gains = CpfGains(safety_distance=1.0, u_max=1.0)
    x, x_d, grad = np.array([0.0, 0.0]), np.array([0.0, 0.0]), np.array([1.0, 0.0])
    fresh = NeighbourEstimate(2, np.array([3.6, 0.0]), np.zeros(2), 0.0, 0.0,
                              np.array([3.6, 0.0]), np.array([-1.0, 0.0]), mutual=True)
    stale = NeighbourEstimate(2, np.array([3.6, 0.0]), np.zeros(2), 0.0, 0.0,
                              np.array([3.6, 0.0]), np.array([-1.0, 0.0]),
                              u_change=np.sqrt(2.0), extra_distance=np.sqrt(2.0) * 1.5)
    u_fresh = safe_pf_command(x, x_d, grad, 1.0, [fresh], gains).value
    u_stale = safe_pf_command(x, x_d, grad, 1.0, [stale], gains).value
    # 0.48 m outside D_s + reach, closing in at sqrt(2) m/s: the row n.u >= sqrt(2) - beta1 *
    # 0.48 makes the vehicle back away at >= 0.45 m/s; fresh and mutual, it need not move
    assert u_fresh[0] > -1e-6 and u_stale[0] < -0.45


def _road6_step(pose, neighbours: dict[int, np.ndarray]):
    """One clf_cbf step of road_3way_6's vehicle 1 at `pose`, its neighbours fresh at t = 0.1."""
    scen = sc.load(SCENARIOS / "road_3way_6.toml")
    ctrl = make_controller(scen["vehicles"][0], scen, "vehicles[0]")
    nbs = {v["id"]: Neighbour(v["id"], 0.1, 0.1, 0.0, 0.0,
                              np.asarray(neighbours.get(v["id"], v["start"]), float),
                              np.zeros(2)) for v in scen["vehicles"][1:]}
    obs = Observation(t=0.1, dt=0.02, tick=5, pose=np.asarray(pose, float), vel=np.zeros(2),
                      neighbours=nbs, target=None, new_target=False, obstacles={},
                      new_obstacles=False)
    return ctrl, ctrl.step(obs)


def test_a_vehicle_squeezed_between_two_neighbours_relaxes_them_and_keeps_every_lane():
    # vehicles 2 and 3 overlap vehicle 1 from ahead and behind, near the south-west kerb: no
    # command keeps both pair rows, so the fallback QP keeps the lane rows hard and relaxes them
    from shoal.control.cbf import lane_rows
    pose = np.array([-35.0, -3.5, 0.0])
    ctrl, out = _road6_step(pose, {2: pose + [1.0, 0.0, 0.0], 3: pose - [1.0, 0.0, 0.0]})
    assert out.qp.status == "fallback" and out.values["fallback_mode"] == 1  # hard_rows
    rows = lane_rows(pose, ctrl.axes, ctrl.lanes, ctrl.beta_lane, 0.0, ctrl.lane_margin)
    rho = max(abs(out.u[0]) / 6.0, abs(out.u[1]) / 3.0)
    assert all(r.a @ out.u + r.b - r.g * rho >= -1e-6 for r in rows)  # every lane row kept


def test_a_vehicle_already_over_a_lane_stops_instead_of_softening_the_lane_row():
    _, out = _road6_step([-35.0, -4.2, 0.0], {})  # its ellipse crosses the kerb at y = -5
    assert out.values["barrier_min_lane"] < 0
    assert out.qp.status == "fallback" and out.values["fallback_mode"] == 2  # stop
    assert np.allclose(out.u, 0.0)  # nothing moves relative to the lane
