"""The clf_cbf lane rows with the derived margin scaled by the command gauge (docs/safety.md
"QPs", "Sampled-data margins") against brute force: random poses near a lane where a vehicle
path runs, the command the real QP (4.23) picks when its CLF pulls in a random direction, held
for one control period in 200 RK4 substeps of the world's FleetModel: the true barrier of the
controller's ellipse never goes below 0, and the QP is never infeasible down to h = 0."""

from __future__ import annotations

import numpy as np
import pytest
from test_sampled_margin import ROUND, _lane_case, controllers, hold, unicycles

from shoal.control.cbf import clf_cbf_qp, lane_rows
from shoal.geometry.lanes import lane_barriers


@pytest.mark.parametrize("name", ["road_3way_6", "road_winding_3"])
def test_gauged_lane_rows_keep_the_lanes_clear_and_feasible_down_to_h_0(name):
    sc, ctrls = controllers(name)
    ctrl, T = ctrls[0], 1.0 / sc["run"]["control_rate"]
    m = ctrl.lane_margin
    assert m > 0.01  # the derived margin, not the old tuned 0.01
    lanes = tuple(ctrl.lanes.values())
    model, rng = unicycles(1, sc["world"]), np.random.default_rng(5)
    moving = 0
    for _ in range(60):
        pose = _lane_case(rng, sc, ctrl, (0.0, 2 * m))
        rows = lane_rows(pose, ctrl.axes, ctrl.lanes, ctrl.beta_lane, 0.0, m)
        d = rng.normal(size=2)
        out = clf_cbf_qp((-d, -1e3), rows, 100.0, ctrl.u_min, ctrl.u_max)  # pull along d
        assert out.status == "solved"  # u = 0 keeps every gauged lane row while h >= 0
        rho = max(abs(out.u[0]) / max(-ctrl.u_min[0], ctrl.u_max[0]),
                  abs(out.u[1]) / ctrl.u_max[1])
        moving += rho > 0.1
        x0 = np.r_[pose, 0.0, 0.0][None]
        for _, x in hold(model, x0, out.u[None], T):
            assert min(lb.h for lb in lane_barriers(lanes, x[0, :3], ctrl.axes)) >= -ROUND
    assert moving >= 10  # the rows let the vehicle move, not only stop
