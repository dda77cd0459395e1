"""Sampled-data margins (docs/safety.md "Sampled-data margins") against brute force.

Per barrier family, random states near the barrier's boundary and commands held for one
control period, integrated in 200 RK4 substeps with the world's own FleetModel:
* the curvature bound: h(t_k + s) >= h_k + s dh/dt(t_k) - s^2 L2 / 2 for any command in the box;
* the margin: commands that satisfy the controllers' real rows with h_margin = the derived
  margin keep the true barrier >= 0 over the whole hold.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from agents.controllers import make_controller
from shoal.control.cbf import lane_rows, obstacle_rows, safety_filter, vehicle_rows
from shoal.control.cpf import CpfGains, NeighbourEstimate, safe_pf_command
from shoal.control.pf import offset_point
from shoal.control.planner import inflate
from shoal.control.sampled_margin import (
    lane_l2,
    margins_for_scenario,
    obstacle_l2,
    sampled_margin,
    vehicle_l2,
)
from shoal.geometry.ellipse import Ellipse, box_corners, fit_to_box, pair_barrier
from shoal.geometry.lanes import lane_barriers
from shoal.geometry.paths import path_from_table
from shoal.scenario import load
from simworld.dynamics import FleetModel

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
SUBSTEPS = 200
ROUND = 1e-9  # float rounding of the barrier solvers and RK4 over one period


def hold(model: FleetModel, x0: np.ndarray, u: np.ndarray, period: float):
    """States (N, 5) at every substep of one period with u held (zero-order hold)."""
    x = x0.copy()
    for k in range(1, SUBSTEPS + 1):
        x = model.step(x, u, np.zeros((len(x), 2)), np.zeros(len(x)), period / SUBSTEPS)
        yield k * period / SUBSTEPS, x


def box_command(rng: np.random.Generator, u_min: np.ndarray, u_max: np.ndarray) -> np.ndarray:
    """A corner of the input box half the time (the extreme motions), else uniform in it."""
    if rng.random() < 0.5:
        return np.where(rng.random(2) < 0.5, u_min, u_max)
    return rng.uniform(u_min, u_max)


def unicycles(n: int, world: dict) -> FleetModel:
    return FleetModel(np.zeros(n, bool), world["v_min"], world["v_max"], world["omega_max"],
                      world["u_max"], 0.0)


def controllers(name: str):
    sc = load(SCENARIOS / f"{name}.toml")
    return sc, [make_controller(v, sc, f"vehicles[{i}]") for i, v in enumerate(sc["vehicles"])]


# --- obstacle (4.3)-(4.5): vessel_obstacles ------------------------------------------------

def _vessel_case(rng, ctrl, e: Ellipse, level: tuple[float, float]):
    """A pose whose p_eps is at a random h in `level` of the grown obstacle ellipse."""
    k = np.sqrt(2.0 * rng.uniform(*level) + 1.0)
    ang = rng.uniform(-np.pi, np.pi)
    p_eps = e.center + k * (np.array([np.cos(ang), np.sin(ang)]) * e.axes) @ \
        np.array([[np.cos(e.angle), np.sin(e.angle)], [-np.sin(e.angle), np.cos(e.angle)]])
    phi = rng.uniform(-np.pi, np.pi)
    return np.r_[p_eps - ctrl.eps[0] * np.array([np.cos(phi), np.sin(phi)]), phi]


def _vessel_setup():
    sc, (ctrl,) = controllers("vessel_obstacles")
    ob = sc["obstacles"][0]
    e = inflate(fit_to_box(box_corners(np.asarray(ob["center"], float), ob["length"],
                                       ob["width"], ob["heading"]), ctrl.ratio), ctrl.reach)
    return sc, ctrl, e, 1.0 / sc["run"]["control_rate"]


def test_obstacle_curvature_bound_holds_for_every_command():
    sc, ctrl, e, T = _vessel_setup()
    l2 = obstacle_l2(T, float(ctrl.u_max[0]), float(ctrl.u_max[1]), float(ctrl.eps[0]),
                     float(min(e.axes)))
    model, rng = unicycles(1, sc["world"]), np.random.default_rng(0)
    for _ in range(60):
        pose = _vessel_case(rng, ctrl, e, (-0.05, 0.0))
        u = box_command(rng, ctrl.u_min, ctrl.u_max)
        row = obstacle_rows(pose, ctrl.eps, {1: e}, 1.0)[0]
        h0, hd = row.h, float(row.a @ u)
        x0 = np.r_[pose, 0.0, 0.0][None]
        for s, x in hold(model, x0, u[None], T):
            assert e.barrier(offset_point(x[0], ctrl.eps)) >= h0 + s * hd - s * s * l2 / 2 - ROUND


def test_obstacle_margin_keeps_the_grown_ellipse_clear():
    sc, ctrl, e, T = _vessel_setup()
    m = margins_for_scenario(sc).obstacle
    assert m == sampled_margin(T, ctrl.beta, obstacle_l2(
        T, float(ctrl.u_max[0]), float(ctrl.u_max[1]), float(ctrl.eps[0]), float(min(e.axes))))
    model, rng = unicycles(1, sc["world"]), np.random.default_rng(1)
    active = 0
    for _ in range(150):
        pose = _vessel_case(rng, ctrl, e, (0.0, 3 * m))
        rows = obstacle_rows(pose, ctrl.eps, {1: e}, ctrl.beta, m)  # (4.5) with the margin
        out = safety_filter(box_command(rng, ctrl.u_min, ctrl.u_max), rows, ctrl.u_min,
                            ctrl.u_max)
        if out.status == "fallback":
            continue
        active += out.status == "solved"
        x0 = np.r_[pose, 0.0, 0.0][None]
        for _, x in hold(model, x0, out.u[None], T):
            assert e.barrier(offset_point(x[0], ctrl.eps)) >= -ROUND
    assert active >= 30  # the row shaped the command in many cases, not only bypasses


# --- lane (4.19)-(4.22): road_3way_6, road_winding_3 -----------------------------------------

def _lane_case(rng, sc, ctrl, level: tuple[float, float]):
    """A pose near a lane where a vehicle path runs, with min lane barrier in `level`."""
    lanes = tuple(ctrl.lanes.values())
    paths = [path_from_table(v["path"], "p") for v in sc["vehicles"]]
    while True:
        path = paths[rng.integers(len(paths))]
        p = path.point(rng.uniform(0.0, path.length))
        phi = rng.uniform(-np.pi, np.pi)
        off = rng.uniform(-np.pi, np.pi)
        direction = np.array([np.cos(off), np.sin(off)])
        target = rng.uniform(*level)
        args = (lanes, p, direction, phi, ctrl.axes, target)
        if _lane_level(0.0, *args) <= 0 or _lane_level(4.0, *args) >= 0:
            continue
        d = brentq(_lane_level, 0.0, 4.0, args=args, xtol=1e-12)
        return np.r_[p + d * direction, phi]


def _lane_level(d, lanes, p, direction, phi, axes, target) -> float:
    return min(lb.h for lb in lane_barriers(lanes, np.r_[p + d * direction, phi], axes)) - target


@pytest.mark.parametrize("name", ["road_3way_6", "road_winding_3"])
def test_lane_curvature_bound_holds_for_every_command(name):
    sc, ctrls = controllers(name)
    ctrl, T = ctrls[0], 1.0 / sc["run"]["control_rate"]
    m = margins_for_scenario(sc)
    lanes = tuple(ctrl.lanes.values())
    model, rng = unicycles(1, sc["world"]), np.random.default_rng(2)
    for _ in range(40):
        pose = _lane_case(rng, sc, ctrl, (-0.05, 0.0))
        u = box_command(rng, ctrl.u_min, ctrl.u_max)
        lbs = lane_barriers(lanes, pose, ctrl.axes)
        x0 = np.r_[pose, 0.0, 0.0][None]
        for s, x in hold(model, x0, u[None], T):
            for lb, now in zip(lbs, lane_barriers(lanes, x[0, :3], ctrl.axes), strict=True):
                if lb.h < 0.5:  # the bound is for a hold on which the barrier reaches 0
                    assert now.h >= lb.h + s * float(lb.row(pose[2]) @ u) \
                        - s * s * m.l2["lane"] / 2 - ROUND


@pytest.mark.parametrize("name", ["road_3way_6", "road_winding_3"])
def test_lane_margin_keeps_the_lanes_clear(name):
    sc, ctrls = controllers(name)
    ctrl, T = ctrls[0], 1.0 / sc["run"]["control_rate"]
    m = margins_for_scenario(sc).lane
    v_abs, w = max(-ctrl.u_min[0], ctrl.u_max[0]), float(ctrl.u_max[1])
    assert m > 0.01  # the old tuned offset is below the bound
    assert m >= sampled_margin(T, ctrl.beta_lane, lane_l2(T, v_abs, w, ctrl.axes, 0.0))
    lanes = tuple(ctrl.lanes.values())
    model, rng = unicycles(1, sc["world"]), np.random.default_rng(3)
    active = 0
    for _ in range(60):
        pose = _lane_case(rng, sc, ctrl, (0.0, 3 * m))
        rows = lane_rows(pose, ctrl.axes, ctrl.lanes, ctrl.beta_lane, m)  # (4.22), margin m
        out = safety_filter(box_command(rng, ctrl.u_min, ctrl.u_max), rows, ctrl.u_min,
                            ctrl.u_max)
        if out.status == "fallback":
            continue
        active += out.status == "solved"
        x0 = np.r_[pose, 0.0, 0.0][None]
        for _, x in hold(model, x0, out.u[None], T):
            assert min(lb.h for lb in lane_barriers(lanes, x[0, :3], ctrl.axes)) >= -ROUND
    assert active >= 10


# --- vehicle pair (4.11)-(4.18), shared rows: road_3way_6 ------------------------------------

def _pair_case(rng, axes, level: tuple[float, float]):
    pose_i = np.array([0.0, 0.0, rng.uniform(-np.pi, np.pi)])
    ang, phi_j, target = rng.uniform(-np.pi, np.pi), rng.uniform(-np.pi, np.pi), \
        rng.uniform(*level)

    def at(d: float) -> np.ndarray:
        return np.array([d * np.cos(ang), d * np.sin(ang), phi_j])
    d = brentq(lambda d: pair_barrier(pose_i, axes, at(d), axes).h - target, 0.5, 40.0,
               xtol=1e-12)
    return pose_i, at(d)


def test_vehicle_pair_curvature_bound_holds_at_12_m_s_closing():
    sc, ctrls = controllers("road_3way_6")  # 50 Hz, v <= 6 m/s each: 12 m/s closing
    ci, cj = ctrls[0], ctrls[1]
    T = 1.0 / sc["run"]["control_rate"]
    l2 = vehicle_l2(T, ci.axes, 6.0, 3.0, cj.axes, 6.0, 3.0)
    assert l2 == margins_for_scenario(sc).l2["vehicle"]
    model, rng = unicycles(2, sc["world"]), np.random.default_rng(4)
    for _ in range(80):
        pi, pj = _pair_case(rng, ci.axes, (-0.05, 0.0))
        u = np.array([box_command(rng, ci.u_min, ci.u_max), box_command(rng, cj.u_min,
                                                                         cj.u_max)])
        pb = pair_barrier(pi, ci.axes, pj, cj.axes)
        h0, hd = pb.h, pb.rate(pi, u[0], pj, u[1])  # (4.17)
        x0 = np.zeros((2, 5))
        x0[0, :3], x0[1, :3] = pi, pj
        for s, x in hold(model, x0, u, T):
            h = pair_barrier(x[0, :3], ci.axes, x[1, :3], cj.axes).h
            assert h >= h0 + s * hd - s * s * l2 / 2 - ROUND


def test_vehicle_pair_margin_keeps_the_ellipses_apart():
    sc, ctrls = controllers("road_3way_6")
    ci, cj = ctrls[0], ctrls[1]
    T = 1.0 / sc["run"]["control_rate"]
    m = margins_for_scenario(sc).vehicle
    model, rng = unicycles(2, sc["world"]), np.random.default_rng(5)
    kept = 0
    for _ in range(150):
        pi, pj = _pair_case(rng, ci.axes, (0.0, 1.5 * m))
        u = []
        for c, me, other in ((ci, pi, pj), (cj, pj, pi)):
            oid = cj.id if c is ci else ci.id
            rows = vehicle_rows(c.id, me, c.axes, {oid: (other, c.axes)}, c.beta_vehicle, m)
            u.append(safety_filter(box_command(rng, c.u_min, c.u_max), rows, c.u_min, c.u_max))
        if any(o.status == "fallback" for o in u):
            continue
        kept += 1
        x0 = np.zeros((2, 5))
        x0[0, :3], x0[1, :3] = pi, pj
        for _, x in hold(model, x0, np.array([o.u for o in u]), T):
            assert pair_barrier(x[0, :3], ci.axes, x[1, :3], cj.axes).h >= -ROUND
    assert kept >= 30


# --- CPF distance barrier (4.24)-(4.27) between integrators: cpf_crossing ---------------------

def test_cpf_rows_need_no_margin_between_integrators():
    sc = load(SCENARIOS / "cpf_crossing.toml")
    T, d_s, u_max = 1.0 / sc["run"]["control_rate"], sc["cpf"]["safety_distance"], \
        sc["world"]["u_max"]
    assert margins_for_scenario(sc).cpf_inner == 0.0
    gains = CpfGains(safety_distance=d_s, u_max=u_max)
    model = FleetModel(np.ones(2, bool), sc["world"]["v_min"], sc["world"]["v_max"],
                       sc["world"]["omega_max"], u_max, 0.0)
    rng = np.random.default_rng(6)
    for case in range(150):
        ang = rng.uniform(-np.pi, np.pi)
        xi = rng.uniform(-3, 3, 2)
        xj = xi + (d_s + rng.uniform(0.0, 0.2)) * np.array([np.cos(ang), np.sin(ang)])
        # each pulled toward a virtual point across the other: the barrier rows decide
        xdi, xdj = xj + rng.normal(0, 1, 2), xi + rng.normal(0, 1, 2)
        grad = np.array([1.0, 0.0])
        mutual = case % 2 == 0
        uj_free = rng.uniform(-u_max, u_max, 2)  # a higher-priority j: any command
        est_j = NeighbourEstimate(2, xj, uj_free, 0.0, 0.0, xdj, grad, mutual=mutual)
        ui = safe_pf_command(xi, xdi, grad, 2.0, [est_j], gains)
        if mutual:  # the reciprocal pair: j keeps its half of the barrier too
            est_i = NeighbourEstimate(1, xi, ui.value, 0.0, 0.0, xdi, grad, mutual=True)
            uj = safe_pf_command(xj, xdj, grad, 2.0, [est_i], gains)
            if uj.fallback:
                continue
            uj = uj.value
        else:
            uj = uj_free  # priority order: the row used j's applied command
        if ui.fallback:
            continue
        x0 = np.zeros((2, 5))
        x0[0, :2], x0[1, :2] = xi, xj
        for _, x in hold(model, x0, np.array([ui.value, uj]), T):
            assert np.hypot(*(x[0, :2] - x[1, :2])) >= d_s - ROUND


def test_margins_of_the_shipped_scenarios_are_finite_and_named():
    for name in ("road_3way_6", "road_winding_3", "vessel_obstacles", "cpf_star",
                 "cpf_crossing"):
        m = margins_for_scenario(load(SCENARIOS / f"{name}.toml"))
        values = [v for v in (m.obstacle, m.lane, m.vehicle, m.cpf_inner, m.cpf_outer)
                  if v is not None]
        assert values and all(np.isfinite(v) and v >= 0 for v in values)
        assert m.unmodelled == []  # disturbance-free, exact neighbour data
    with pytest.raises(ValueError, match="beta T"):
        sampled_margin(0.1, 20.0, 1.0)
