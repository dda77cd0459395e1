"""The shipped winding-road scenario (sec. 4.2.3 layout): the road is one a car fits on, and
three vehicles at the [ref] speeds get through it safely."""

import numpy as np
import pytest
from fleet import SCENARIOS, run_fleet

from shoal import scenario as sc
from shoal.geometry.body import vehicle_body
from shoal.geometry.lanes import lane_barrier, lanes_from_scenario
from shoal.geometry.paths import path_from_table


def test_road_winding_3_has_three_11_point_lanes_and_bodies_on_their_paths_clear_them():
    scen = sc.load(SCENARIOS / "road_winding_3.toml")
    lanes = lanes_from_scenario(scen)
    assert [len(t["control_points"]) for t in scen["lanes"]] == [11, 11, 11]
    assert len(scen["vehicles"]) == 3 and scen["run"]["control_rate"] == 100.0
    assert {v["id"]: v.get("params", {}).get("v_d", scen["controller"]["v_d"])
            for v in scen["vehicles"]} == {1: 6.0, 2: 8.0, 3: 6.0}
    for i, v in enumerate(scen["vehicles"]):
        path = path_from_table(v["path"], f"vehicles[{i}].path")
        body = vehicle_body(v, scen, f"vehicles[{i}]")
        margin = scen["controller"]["margin"]
        for gamma in np.linspace(0.0, path.length, 400):
            p, d = path.point(gamma), path.tangent(gamma)
            pose = np.r_[p, np.arctan2(d[1], d[0])]  # body on its path, along it
            for curve in lanes.values():
                # the body as the controllers inflate it ([controller].margin) fits too
                assert lane_barrier(curve, pose, body.axes + margin).h > 0


@pytest.mark.e2e
def test_three_vehicles_at_6_and_8_m_s_through_the_narrowing_junction_all_arrive_safely(
        tmp_path):
    # separate OS processes over Zenoh in lockstep, the world's exact check every physics step
    run = run_fleet(tmp_path / "run", str(SCENARIOS / "road_winding_3.toml"))
    assert run.proc.returncode == 0, run.proc.stderr
    s = run.summary
    assert s["mode"] == "lockstep" and s["lockstep"]["wait_timeouts_total"] == 0
    assert s["safety"]["violations"] == 0 and s["safety"]["min_clearance_m"] > 0
    assert s["safety"]["barrier_min"]["lane"] >= -1e-6  # the controllers' lane barriers too
    assert s["qp"]["fallbacks"] == 0 and s["qp"]["infeasible"] == 0
    assert s["goals"]["reached"] == s["goals"]["total"] == 3  # every path end
    assert s["safety"]["sampled_margins"]["unmodelled"] == []  # the bound covers this run
