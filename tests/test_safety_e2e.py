"""Safety filter (4.5) and CLF-CBF path following (4.23) end to end: separate OS
processes over Zenoh, with the world's exact check of the true ellipses and lanes every physics
step (`[safety] exact_check = true` in the scenario files)."""

import numpy as np
import pytest
from fleet import SCENARIOS, run_fleet
from mcap.reader import make_reader

from proto import decode

pytestmark = pytest.mark.e2e

BARRIER_FLOOR = -1e-6  # every barrier value the controllers used, at every control step
PATH_BACK = 0.3  # m: path error after each avoidance


def _run(factory, scenario: str, *args: str):
    out = factory.mktemp(scenario) / "run"
    run = run_fleet(out, str(SCENARIOS / f"{scenario}.toml"), *args)
    assert run.proc.returncode == 0, run.proc.stderr
    return run


@pytest.fixture(scope="module")
def vessel(tmp_path_factory):  # detection at 15.8 s, first goal (past the obstacle) at ~80 s
    return _run(tmp_path_factory, "vessel_obstacles", "--duration", "85")


@pytest.fixture(scope="module")
def vessel_no_planner(tmp_path_factory):  # straight leg through the obstacle; filter acts ~31-52 s
    return _run(tmp_path_factory, "vessel_obstacles", "--duration", "62",
                "--set", "controller.planner=false")


@pytest.fixture(scope="module")
def road(tmp_path_factory):
    return _run(tmp_path_factory, "road_3way")


@pytest.fixture(scope="module")
def road6(tmp_path_factory):  # v_d = 6 m/s ([ref]), the full 40 s: the last goal at ~28.5 s
    return _run(tmp_path_factory, "road_3way_6")


def _agent(run, vid: int) -> dict[str, np.ndarray]:
    with np.load(run.run_dir / "series" / f"agent-{vid}.npz") as z:
        return {k: z[k] for k in z.files}


def _assert_safe(s: dict) -> None:
    assert s["safety"]["violations"] == 0
    assert s["safety"]["min_clearance_m"] > 0
    assert all(v >= BARRIER_FLOOR for v in s["safety"]["barrier_min"].values() if v is not None)
    assert s["qp"]["fallbacks"] == 0 and s["qp"]["infeasible"] == 0


def test_vessel_goes_round_the_obstacle_on_the_planner_path(vessel):
    s = vessel.summary
    _assert_safe(s)
    assert s["safety"]["barrier_min"]["obstacle"] is not None  # it was detected
    a = _agent(vessel, 1)
    replan_t = a["t"][np.flatnonzero(np.diff(a["v_replans"])) + 1]
    assert replan_t.size >= 1 and replan_t[0] < 30  # new B-spline on detection
    assert s["goals"]["times_s"]["1"] and s["goals"]["reached"] >= 1  # past the obstacle
    assert s["goals"]["total"] == 3
    assert s["vehicles"][0]["path_error_max"] < PATH_BACK  # the new path is followed throughout


def test_safety_filter_alone_keeps_the_vessel_out_with_the_planner_off(vessel_no_planner):
    s = vessel_no_planner.summary
    _assert_safe(s)  # the world's exact check of the true hull and obstacle ellipses
    a = _agent(vessel_no_planner, 1)
    assert (a["v_replans"] == 0).all()  # the path still goes straight through the obstacle
    solved = np.flatnonzero(a["qp_status"] == "solved")
    assert solved.size > 0  # the filter changed the command
    e_during = a["v_path_error"][solved]
    assert e_during.max() > 2.0  # it left the path to go round
    after = a["v_path_error"][solved[-1]:]
    assert after[-1] < PATH_BACK  # and came back to it


def test_an_infeasible_qp_falls_back_and_is_reported(tmp_path_factory):
    # p_eps starts on the obstacle's centre: grad h = 0 there, so (4.5) asks 0 >= beta/2.
    run = _run(tmp_path_factory, "vessel_obstacles", "--duration", "2",
               "--set", "vehicles.0.start=[59.0, 1.0, 0.0]")
    s = run.summary
    assert s["qp"]["fallbacks"] > 0 and s["qp"]["fallbacks"] == s["qp"]["solves"]
    a = _agent(run, 1)
    assert (a["qp_status"] == "fallback").all() and a["fallback"].all()
    assert np.isfinite(a["u"]).all()
    assert s["safety"]["violations"] == 1  # the world saw it start inside
    with open(run.run_dir / "run.mcap", "rb") as fh:  # the report as a recording viewer sees it
        diags = [decode(m.data).diag for _, ch, m in make_reader(fh).iter_messages()
                 if ch.topic.endswith("/vehicle/1/cmd") and ch.message_encoding == "msgpack"]
    assert diags and all(d.qp_status == "fallback" for d in diags)


def _road_checks(run, exited: list[int], avoided: list[int] | None = None) -> None:
    s = run.summary
    _assert_safe(s)
    assert s["safety"]["barrier_min"]["vehicle"] is not None
    assert s["safety"]["barrier_min"]["lane"] is not None
    assert s["goals"]["total"] == len(s["vehicles"])
    assert sorted(int(v) for v, t in s["goals"]["times_s"].items() if t) == exited
    for vid in exited if avoided is None else avoided:
        e = _agent(run, vid)["v_path_error"]
        assert e.max() > 1.0, vid  # it left its path to avoid ...
        assert (e[int(np.argmax(e)):] < PATH_BACK).any() and e[-1] < PATH_BACK, vid  # ... and back


def test_two_road_vehicles_cross_the_junction_safely(road):
    _road_checks(road, exited=[1, 2])
    assert road.summary["qp"]["solves"] == 2 * 751


def test_six_road_vehicles_at_6_m_s_keep_apart_and_inside_the_lanes_and_all_arrive(road6):
    s = road6.summary
    # 0 violations in the world's exact check, 0 fallbacks, every path end reached
    _road_checks(road6, exited=[1, 2, 3, 4, 5, 6], avoided=[1, 2])
    assert s["qp"]["solves"] == 6 * 2001
    assert s["mode"] == "lockstep" and s["lockstep"]["wait_timeouts_total"] == 0
    for vid in range(1, 7):  # never needed the fallback's stop or relaxed vehicle rows
        assert (_agent(road6, vid)["v_fallback_mode"] == 0).all()
