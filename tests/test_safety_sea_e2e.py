"""The vessel safety filter at sea end to end (docs/safety.md "Robust to the sea"): current,
gusts, position noise and autopilot lag in the world process, the robust rows in the vessel's
agent process, over Zenoh, with the world's exact check of the true hull and obstacle."""

import numpy as np
import pytest
from fleet import SCENARIOS, run_fleet

from shoal.control.pf import offset_point
from shoal.control.planner import inflate
from shoal.geometry.ellipse import box_corners, fit_to_box
from shoal.scenario import load

pytestmark = pytest.mark.e2e

SEA = SCENARIOS / "vessel_obstacles_sea.toml"


def _run(factory, name: str, *args: str):
    run = run_fleet(factory.mktemp(name) / "run", str(SEA), *args)
    assert run.proc.returncode == 0, run.proc.stderr
    return run


def _assert_safe(s: dict) -> None:
    assert s["safety"]["violations"] == 0 and s["safety"]["min_clearance_m"] > 0
    assert s["qp"]["fallbacks"] == 0 and s["qp"]["infeasible"] == 0


def test_the_vessel_reaches_every_goal_at_sea_without_touching_the_obstacle(tmp_path_factory):
    s = _run(tmp_path_factory, "sea").summary
    _assert_safe(s)
    assert s["safety"]["barrier_min"]["obstacle"] is not None  # it was detected
    assert s["goals"]["reached"] == s["goals"]["total"] == 3


def test_the_filter_alone_keeps_the_vessel_centre_out_at_sea(tmp_path_factory):
    # planner off: the straight leg goes through the obstacle, only the rows avoid it
    run = _run(tmp_path_factory, "sea_filter", "--duration", "100",
               "--set", "controller.planner=false", "--set", "vehicles.0.goals=[[120.0, 0.0]]")
    _assert_safe(run.summary)
    with np.load(run.run_dir / "series" / "agent-1.npz") as a:
        assert (a["qp_status"] == "solved").sum() > 50  # the filter changed the command
    # the true centre (world series, every control tick) stayed outside the obstacle grown by
    # the hull's reach, the set the rows protect through the look-ahead point
    sc = load(SEA)
    ob, safety = sc["obstacles"][0], sc["safety"]
    fit = fit_to_box(box_corners(np.asarray(ob["center"], float), ob["length"], ob["width"],
                                 ob["heading"]), safety["obstacle_axis_ratio"])
    reach = inflate(fit, safety["body_axes"][0] + abs(1.0 - safety["body_offset"]))
    with np.load(run.run_dir / "series" / "world.npz") as w:
        poses = w["pose"]
    assert min(reach.barrier(offset_point(p, np.array([1.0, 0.0]))) for p in poses) > 0
    assert poses[-1, 0] > reach.center[0] + max(reach.axes)  # and it got round, east of it
