"""Safe cooperative path following through real processes and Zenoh (thesis 4.3.5).

Four fleet runs, each shared by several tests: the crossing without priorities (deadlock),
the crossing with priorities and the supervisor killed at 6 s (after every vehicle has crossed),
the crossing with an agent killed and restarted before anyone crosses, and the eight-vehicle
star with priorities."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fleet import SCENARIOS, FleetRun, run_fleet

pytestmark = pytest.mark.e2e

SUPERVISOR_KILL_S = 6.0  # after the last crossing (about 5 s)
OUTAGE = (2.5, 4.5)  # s: agent 3 killed before anyone crosses, restarted 2 s later


@pytest.fixture(scope="module")
def deadlocked(tmp_path_factory: pytest.TempPathFactory) -> FleetRun:
    run = run_fleet(tmp_path_factory.mktemp("cpf_off"), str(SCENARIOS / "cpf_crossing.toml"),
                    "--set", "priorities=false", "--duration", "7", timeout=240)
    assert run.proc.returncode == 0, run.proc.stderr
    return run


@pytest.fixture(scope="module")
def crossing(tmp_path_factory: pytest.TempPathFactory) -> FleetRun:
    run = run_fleet(tmp_path_factory.mktemp("cpf_on"), str(SCENARIOS / "cpf_crossing.toml"),
                    "--duration", "10", "--set", "restart.supervisor=false", "--fault",
                    f'kind="kill", process="supervisor", at={SUPERVISOR_KILL_S}', timeout=240)
    assert run.proc.returncode == 0, run.proc.stderr
    return run


@pytest.fixture(scope="module")
def outage(tmp_path_factory: pytest.TempPathFactory) -> FleetRun:
    run = run_fleet(tmp_path_factory.mktemp("cpf_outage"), str(SCENARIOS / "cpf_crossing.toml"),
                    "--fault", f'kind="kill", process="agent-3", at={OUTAGE[0]}, '
                    f"restart_after={OUTAGE[1] - OUTAGE[0]}", timeout=240)
    assert run.proc.returncode == 0, run.proc.stderr
    return run


@pytest.fixture(scope="module")
def star(tmp_path_factory: pytest.TempPathFactory) -> FleetRun:
    run = run_fleet(tmp_path_factory.mktemp("cpf_star"), str(SCENARIOS / "cpf_star.toml"),
                    "--duration", "14", timeout=300)  # the last passes at 12.1 s (docs/cpf.md)
    assert run.proc.returncode == 0, run.proc.stderr
    return run


def agent_series(run: FleetRun, vid: int) -> dict[str, np.ndarray]:
    with np.load(Path(run.run_dir) / "series" / f"agent-{vid}.npz") as z:
        return {k: z[k] for k in z.files}


def test_without_priorities_the_crossing_deadlocks_without_collision(
        deadlocked: FleetRun) -> None:
    s = deadlocked.summary
    assert s["deadlock"]["detected"] is True
    assert 2.0 < s["deadlock"]["time_s"] < 6.0  # virtual points meet about 3.5 s
    assert sorted(s["deadlock"]["positions"]) == ["1", "2", "3"]
    assert s["crossing"]["order"] == []  # nobody got through
    assert s["min_vehicle_distance_m"] >= s["safety_distance_m"] == 1.0
    assert s["min_virtual_point_distance_m"] >= s["safety_distance_m"]


def test_with_priorities_vehicles_cross_one_at_a_time_in_priority_order(
        crossing: FleetRun) -> None:
    s = crossing.summary
    assert s["crossing"]["order"] == [2, 1, 3]
    times = s["crossing"]["times_s"]
    assert times[0] < times[1] < times[2]
    assert s["deadlock"]["detected"] is False
    assert s["min_vehicle_distance_m"] >= s["safety_distance_m"]
    assert s["min_virtual_point_distance_m"] >= s["safety_distance_m"]
    assert s["qp"]["fallbacks"] == 0


def test_after_the_crossing_consensus_and_path_speed_return(crossing: FleetRun) -> None:
    s = crossing.summary
    assert s["final_consensus_error"] < 0.1
    v_d = 2.0
    for vid in (1, 2, 3):
        speed = agent_series(crossing, vid)["gamma_dot"]
        # back to v_d within the deadlock criterion's 5 % of v_d
        assert abs(speed[-1] - v_d) < 0.05 * v_d, (vid, speed[-1])


def test_agents_keep_the_vector_and_report_the_lost_supervisor(crossing: FleetRun) -> None:
    lost = crossing.summary["supervisor_lost"]
    assert lost["lost"] is True
    assert sorted(lost["agents"]) == ["1", "2", "3"]
    for t in lost["agents"].values():
        assert SUPERVISOR_KILL_S - 0.1 <= t <= SUPERVISOR_KILL_S + 1.0
    # the priorities stay the scenario's desired (2, 3, 1) to the end
    for vid, prio in ((1, 2), (2, 3), (3, 1)):
        assert agent_series(crossing, vid)["v_priority"][-1] == prio


def test_star_all_eight_pass_without_deadlock(star: FleetRun) -> None:
    s = star.summary
    assert sorted(s["crossing"]["order"]) == list(range(1, 9))
    assert s["deadlock"]["detected"] is False
    assert s["supervisor_lost"]["lost"] is False
    changes = s["priority_changes"]
    assert changes["count"] == len(changes["times_s"]) > 0  # Algorithm 1 had to act here


def test_star_no_distance_below_the_safety_distance(star: FleetRun) -> None:
    s = star.summary
    assert s["min_vehicle_distance_m"] >= s["safety_distance_m"]
    assert s["min_virtual_point_distance_m"] >= s["safety_distance_m"]


def test_the_others_cross_while_a_dead_agent_is_away(outage: FleetRun) -> None:
    """Its token gone, the others know its vehicle stopped (agents/still.py): they go on with
    D_s kept instead of waiting for it to come back (docs/cpf.md "Dead neighbours")."""
    s = outage.summary
    assert [r["process"] for r in s["restarts"]] == ["agent-3"]
    assert s["crossing"]["order"] == [2, 1, 3]
    assert s["crossing"]["times_s"][0] < OUTAGE[1]  # the first crossed before 3 was back
    assert s["deadlock"]["detected"] is False
    assert s["min_vehicle_distance_m"] >= s["safety_distance_m"]
    assert s["min_virtual_point_distance_m"] >= s["safety_distance_m"]
    assert s["qp"]["fallbacks"] == 0
