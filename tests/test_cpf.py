"""Safe cooperative path following (thesis sec. 4.3): QP rows, gating, and the crossing of
sec. 4.3.5 in an in-test integrator loop (x += u dt) with the "cpf" controller."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from agents.controller import ControlOutput, Neighbour, Observation
from agents.controllers import make_controller
from shoal.control.cpf import (
    CpfGains,
    NeighbourEstimate,
    cooperative_rate,
    higher_priority,
    safe_pf_command,
)
from shoal.errors import ScenarioError
from shoal.results.deadlock import crossing_order, detect_deadlock
from shoal.scenario import load
from supervisor.priority import consistency_graph, consistent_priorities

CROSSING = Path(__file__).resolve().parents[1] / "scenarios" / "cpf_crossing.toml"
QP_EPS = 1e-6  # well above piqp's eps_abs = 1e-9 used by solve_qp


def neighbour(j: int, x_d, grad, gamma: float, theta: float, x=None, u=(0.0, 0.0),
              mutual: bool = False) -> NeighbourEstimate:
    x_d = np.asarray(x_d, float)
    return NeighbourEstimate(j, x_d if x is None else np.asarray(x, float), np.asarray(u, float),
                             gamma, theta, x_d, np.asarray(grad, float), mutual)


# ---------------------------------------------------------------- QP rows (pure math)

def test_top_priority_vehicle_moves_freely() -> None:
    """(4.34) for the top-priority vehicle: no kept neighbour, V_ci = 0, theta = v_d exactly."""
    gains = CpfGains(v_d=2.0)
    kept = higher_priority(2, {1: 2, 2: 3, 3: 1}, [1, 3])
    assert kept == []
    sol = cooperative_rate(0.0, np.zeros(2), np.array([1.0, 0.0]), [], gains)
    assert sol.status == "solved" and float(sol.value) == pytest.approx(2.0, abs=1e-8)
    assert sol.active == []
    # the lowest keeps one barrier per higher-priority neighbour
    assert higher_priority(3, {1: 2, 2: 3, 3: 1}, [1, 2]) == [1, 2]


def test_virtual_point_barrier_slows_down_and_is_reported_active() -> None:
    """(4.30): j stands still 1.5 m ahead on the same line; with D_s = 1 and beta2 = 2 the row
    allows at most theta = beta2 (1.5 - 1) = 1 m/s, so theta = 1 and C_gamma_ij = 0."""
    gains = CpfGains(safety_distance=1.0, v_d=2.0, beta2=2.0)
    ahead = neighbour(7, [1.5, 0.0], [0.0, 1.0], gamma=0.0, theta=0.0)
    sol = cooperative_rate(0.0, np.zeros(2), np.array([1.0, 0.0]), [ahead], gains)
    assert float(sol.value) == pytest.approx(1.0, abs=1e-6)
    assert sol.active == [7] and abs(sol.barrier[7]) < 1e-6


def test_consensus_clf_speeds_up_a_vehicle_that_lags() -> None:
    """(4.28)-(4.29): a neighbour 5 m ahead in gamma, far away in space: theta > v_d."""
    gains = CpfGains(v_d=2.0)
    far = neighbour(4, [100.0, 100.0], [1.0, 0.0], gamma=5.0, theta=2.0)
    sol = cooperative_rate(0.0, np.zeros(2), np.array([1.0, 0.0]), [far], gains)
    assert float(sol.value) > 2.5 and sol.active == []


def test_inner_barrier_row_holds_at_the_solution() -> None:
    """(4.27): the virtual point is beyond a neighbour 1.2 m ahead that moves toward i at
    0.5 m/s: PF alone would drive forward, the row C_ij >= 0 allows at most u_x = -0.1."""
    gains = CpfGains(safety_distance=1.0, beta1=2.0)
    nb = neighbour(5, [1.2, 0.0], [1.0, 0.0], 0.0, 0.0, x=[1.2, 0.0], u=[-0.5, 0.0])
    sol = safe_pf_command(np.zeros(2), np.array([3.0, 0.0]), np.array([1.0, 0.0]), 2.0, [nb],
                          gains)
    n = np.array([-1.0, 0.0])  # (x_i - x_j)/|x_i - x_j|
    c_ij = n @ (sol.value - nb.u) + gains.beta1 * (1.2 - 1.0)
    assert sol.status == "solved" and c_ij >= -QP_EPS
    assert sol.value[0] == pytest.approx(-0.1, abs=1e-6)
    assert sol.active == [5]


def test_infeasible_inner_qp_falls_back_to_stop_and_says_so() -> None:
    """Two neighbours squeezing from both sides with u_max = 0.1: no command is safe."""
    gains = CpfGains(safety_distance=1.0, beta1=1.0, u_max=0.1)
    left = neighbour(1, [-0.9, 0.0], [1.0, 0.0], 0.0, 0.0, x=[-0.9, 0.0], u=[2.0, 0.0])
    right = neighbour(2, [0.9, 0.0], [1.0, 0.0], 0.0, 0.0, x=[0.9, 0.0], u=[-2.0, 0.0])
    sol = safe_pf_command(np.zeros(2), np.zeros(2), np.array([1.0, 0.0]), 0.0, [left, right],
                          gains)
    assert sol.status == "infeasible" and sol.fallback
    assert np.array_equal(sol.value, np.zeros(2))


# ---------------------------------------------------------------- crossing loop (sec. 4.3.5)

@dataclass
class Run:
    t: list[float] = field(default_factory=list)
    x: dict[int, list[np.ndarray]] = field(default_factory=dict)
    gamma: dict[int, list[float]] = field(default_factory=dict)
    theta: dict[int, list[float]] = field(default_factory=dict)
    virtual: dict[int, list[np.ndarray]] = field(default_factory=dict)
    statuses: set[str] = field(default_factory=set)
    priorities: list[dict[int, int]] = field(default_factory=list)
    safety_distance: float = 0.0

    def arrays(self, series: dict) -> dict[int, np.ndarray]:
        return {i: np.array(v) for i, v in series.items()}

    def min_distance(self, series: dict) -> float:
        a = self.arrays(series)
        ids = sorted(a)
        return min(float(np.min(np.linalg.norm(a[i] - a[j], axis=1)))
                   for i in ids for j in ids if i < j)


def run_crossing(priorities: bool, supervisor: bool = False, duration: float = 10.0) -> Run:
    """Integrate x += u dt for the cpf_crossing scenario with the 'cpf' controllers.

    Gated runs solve in decreasing priority order, so each vehicle sees the current-step
    command of every higher-priority vehicle (the only ones it needs); ungated runs solve all
    vehicles on the previous step's information. With `supervisor`, Algorithm 1 runs every step
    on the previous step's active reports, as the supervisor process does."""
    scen = load(CROSSING, [f"priorities={'true' if priorities else 'false'}"])
    dt = 1.0 / scen["run"]["control_rate"]
    ctrls = {v["id"]: make_controller(v, scen, f"vehicles[{k}]")
             for k, v in enumerate(scen["vehicles"])}
    desired = {v["id"]: v["priority"] for v in scen["vehicles"]}
    x = {v["id"]: np.array(v["start"][:2]) for v in scen["vehicles"]}
    last: dict[int, ControlOutput] = {}
    reports: dict[int, set[int]] = {}
    run = Run(safety_distance=scen["cpf"]["safety_distance"])
    for tick in range(int(round(duration / dt))):
        t = tick * dt
        prio = dict(desired)
        if supervisor:
            prio = consistent_priorities(desired, consistency_graph(reports, nodes=desired))
        order = sorted(ctrls, key=lambda i: -prio[i]) if priorities else sorted(ctrls)
        fresh: dict[int, ControlOutput] = {}
        for i in order:
            nbs = {}
            for j in ctrls:
                if j == i:
                    continue
                if j in fresh or j in last:
                    out_j, t_j = (fresh[j], t) if j in fresh else (last[j], t - dt)
                    nbs[j] = Neighbour(j, t_j, t, out_j.gamma, out_j.gamma_dot,
                                       np.array([*x[j], 0.0]), out_j.u)
            obs = Observation(t, dt, tick, np.array([*x[i], 0.0]), np.zeros(2), nbs,
                              priorities=prio if supervisor else {})
            fresh[i] = ctrls[i].step(obs)
        reports = {i: set(o.qp.active) | set(o.qp.active_gamma) for i, o in fresh.items()}
        run.t.append(t)
        run.priorities.append(prio)
        for i, o in fresh.items():
            run.x.setdefault(i, []).append(x[i].copy())
            run.gamma.setdefault(i, []).append(o.gamma)
            run.theta.setdefault(i, []).append(o.gamma_dot)
            run.virtual.setdefault(i, []).append(ctrls[i].path.point(o.gamma))
            run.statuses.add(o.qp.status)
            assert np.all(np.isfinite(o.u))
        for i, o in fresh.items():
            x[i] = x[i] + o.u * dt
        last = fresh
    return run


def crossing(run: Run, scen_paths: dict) -> dict[str, list]:
    dirs = {i: p.tangent(0.0) for i, p in scen_paths.items()}
    return crossing_order(np.array(run.t), run.arrays(run.x), np.zeros(2), dirs)


@pytest.fixture(scope="module")
def paths() -> dict:
    scen = load(CROSSING)
    c = make_controller(scen["vehicles"][0], scen, "vehicles[0]")
    return c.paths


def test_without_priorities_the_crossing_deadlocks_without_collision(paths: dict) -> None:
    run = run_crossing(priorities=False)
    d_s = run.safety_distance
    lengths = {i: p.length for i, p in paths.items()}
    dl = detect_deadlock(np.array(run.t), run.arrays(run.theta), 2.0, run.arrays(run.x),
                         run.arrays(run.gamma), lengths)
    assert dl["detected"]
    assert crossing(run, paths)["order"] == []  # nobody passes the crossing
    assert run.min_distance(run.x) >= d_s - QP_EPS
    assert run.min_distance(run.virtual) >= d_s - QP_EPS
    gam = run.arrays(run.gamma)
    assert max(abs(gam[i][-1] - gam[j][-1]) for i in gam for j in gam) < 0.1  # consensus kept
    assert run.statuses == {"solved"}


@pytest.mark.parametrize("supervisor", [False, True])
def test_with_priorities_vehicles_cross_in_priority_order(paths: dict, supervisor: bool) -> None:
    run = run_crossing(priorities=True, supervisor=supervisor)
    d_s = run.safety_distance
    passed = crossing(run, paths)
    assert passed["order"] == [2, 1, 3]  # alpha_d = (2, 3, 1): vehicle 2, then 1, then 3
    assert run.min_distance(run.x) >= d_s - QP_EPS  # one at a time: never closer than D_s
    assert run.min_distance(run.virtual) >= d_s - QP_EPS
    gam, theta = run.arrays(run.gamma), run.arrays(run.theta)
    assert max(abs(gam[i][-1] - gam[j][-1]) for i in gam for j in gam) < 0.1  # consensus back
    assert all(abs(theta[i][-1] - 2.0) < 0.05 for i in theta)  # speed assignment back
    lengths = {i: p.length for i, p in paths.items()}
    assert not detect_deadlock(np.array(run.t), theta, 2.0, gamma=gam,
                               path_length=lengths)["detected"]
    assert run.statuses == {"solved"}
    if supervisor:  # the desired priorities are already consistent with the active graph
        assert all(p == {1: 2, 2: 3, 3: 1} for p in run.priorities)


def test_supervisor_vector_overrides_desired_priorities() -> None:
    """A priority vector from the supervisor (obs.priorities) replaces the desired one. Vehicle
    3 is 0.5 m before the crossing, vehicle 1 1 m before it on its own line, both at 2 m/s:
    on top, vehicle 3 keeps no constraint and runs at v_d; lowest (the desired vector), it
    yields to vehicle 1 through an active C_gamma_31 row."""
    scen = load(CROSSING)
    ctrl = make_controller(scen["vehicles"][2], scen, "vehicles[2]")  # vehicle 3
    p1 = ctrl.paths[1].point(6.0)
    close = Neighbour(1, 0.0, 0.0, 6.0, 2.0, np.array([*p1, 0.0]), 2.0 * ctrl.paths[1].tangent(6.0))
    pose = np.array([*ctrl.path.point(6.5), 0.0])
    ctrl.gamma = 6.5
    top = ctrl.step(Observation(0.0, 0.02, 0, pose, np.zeros(2), {1: close},
                                priorities={1: 1, 2: 2, 3: 3}))
    assert top.gamma_dot == pytest.approx(2.0, abs=1e-8)
    assert top.values["priority"] == 3.0
    assert top.qp.active == [] and top.qp.active_gamma == []
    ctrl.gamma = 6.5
    low = ctrl.step(Observation(0.0, 0.02, 0, pose, np.zeros(2), {1: close}))
    assert low.values["priority"] == 1.0
    assert low.gamma_dot < 1.0 and low.qp.active_gamma == [1]


def test_cpf_needs_the_integrator_model() -> None:
    with pytest.raises(ScenarioError, match="integrator"):
        load(CROSSING, ["vehicles.0.model=\"unicycle\""])
    with pytest.raises(ScenarioError, match="distinct"):
        load(CROSSING, ["vehicles.0.priority=3"])


def test_incompatible_virtual_point_barriers_fall_back_to_least_violation() -> None:
    """(4.30) with two neighbours on i's line, 1.1 m behind and 1.1 m ahead, both closing in at
    2 m/s: one row needs theta >= 1.8, the other theta <= -1.8. The QP is infeasible; the
    fallback splits the violation (theta = 0 by symmetry) and says so."""
    gains = CpfGains(safety_distance=1.0, beta2=2.0)
    behind = neighbour(1, [-1.1, 0.0], [1.0, 0.0], 0.0, 2.0)
    ahead = neighbour(2, [1.1, 0.0], [-1.0, 0.0], 0.0, 2.0)
    sol = cooperative_rate(0.0, np.zeros(2), np.array([1.0, 0.0]), [behind, ahead], gains)
    assert sol.status == "infeasible" and sol.fallback
    assert float(sol.value) == pytest.approx(0.0, abs=1e-4)
