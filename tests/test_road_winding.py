"""The shipped winding-road scenario (sec. 4.2.3 layout): the road is one a car fits on."""

import numpy as np
from fleet import SCENARIOS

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
