"""Fault injection and recovery through the real fleet: kills, restarts, a freeze, a recorder
crash and a partition in one lockstep run of the default scenario (docs/faults.md)."""

import json

import pytest
from fleet import run_fleet
from mcap.reader import make_reader

from proto import Clock, decode

pytestmark = pytest.mark.e2e

FAULTS = [
    'kind="kill", process="agent-2", at=8, restart_after=2',
    'kind="kill", process="supervisor", at=10',
    'kind="freeze", process="agent-3", at=14, duration=3',
    'kind="kill", process="recorder", at=18',
    'kind="partition", at=20, duration=5, groups=[[1], [2, 3]]',
]


@pytest.fixture(scope="module")
def fault_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("faults") / "run"
    args = ["--duration", "30", "--seed", "4"]
    for f in FAULTS:
        args += ["--fault", f]
    run = run_fleet(out, *args)
    assert run.proc.returncode == 0, run.proc.stderr
    return run


def test_faults_are_injected_at_their_sim_times(fault_run):
    injected = fault_run.summary["faults"]["injected"]
    assert [(e["action"], e["process"], e["at"]) for e in injected] == [
        ("kill", "agent-2", 8.0), ("kill", "supervisor", 10.0), ("stop", "agent-3", 14.0),
        ("cont", "agent-3", 17.0), ("kill", "recorder", 18.0)]
    # executed on the first clock tick at or after `at` (the actual sim time is logged)
    assert all(0 <= e["t"] - e["at"] < 0.15 for e in injected), injected
    planned = fault_run.summary["faults"]["planned"]
    assert planned[4]["links"] == ["vehicle1->vehicle2", "vehicle1->vehicle3",
                                   "vehicle2->vehicle1", "vehicle3->vehicle1"]


def test_killed_processes_restart_and_the_agent_rejoins_within_2_s(fault_run):
    s = fault_run.summary
    restarts = {r["process"]: r for r in s["restarts"]}
    assert set(restarts) == {"agent-2", "supervisor", "recorder"}
    assert 10.0 <= restarts["agent-2"]["t"] < 10.15
    assert 0 < restarts["agent-2"]["rejoin_time_s"] <= 2.0
    agent2 = [p for p in s["processes"] if p["role"] == "agent" and p["id"] == 2]
    assert [p["exit_code"] for p in agent2] == [-9, 0]  # the killed one, then its successor
    assert all(p["exit_code"] == 0 for p in s["processes"] if not p.get("fault_killed"))
    v2 = next(v for v in s["vehicles"] if v["id"] == 2)
    assert v2["path_error_final"] < 0.2  # back on its path after the restart


def test_a_frozen_agent_costs_one_lockstep_timeout_and_gets_the_failsafe(fault_run):
    world = json.loads((fault_run.run_dir / "stats" / "world.json").read_text())
    assert world["lockstep_timeouts"] == 1
    assert world["failsafe_ticks"]["3"] > 0 and world["failsafe_ticks"]["2"] > 0
    assert world["failsafe_ticks"]["1"] == 0
    assert fault_run.summary["sim_time_s"] == pytest.approx(30.0)


def test_recording_survives_the_recorder_crash(fault_run):
    run_dir = fault_run.run_dir
    assert sorted(p.name for p in (run_dir / "segments").iterdir()) == ["run.1.mcap", "run.mcap"]
    run_id = json.loads((run_dir / "run.json").read_text())["run_id"]
    with open(run_dir / "run.mcap", "rb") as fh:  # finished: make_reader opens it
        times = [c.states[0].t for c in (decode(m.data, Clock) for _, _, m in
                                          make_reader(fh).iter_messages(
                                              topics=[f"shoal/{run_id}/clock"])) if c.states]
    assert times[0] == 0.0 and times[-1] == pytest.approx(30.0)
    assert any(t < 18.0 for t in times) and any(t > 20.0 for t in times)
    # what is lost: the crashed writer's last chunk and the restart gap, nothing after
    assert len(times) > 0.5 * 301


def test_a_one_vehicle_fleet_pauses_for_its_restarted_agent_and_it_resumes_its_route(tmp_path):
    """With its only agent dead the lockstep world has no Command to wait for, and still
    handles what comes in: the launcher's pause (sim time waits while the agent boots), the
    new token and the new agent's Commands. Before, none of them was handled: in a
    vessel_obstacles_sea campaign the world ran 47 s of sim time while the agent booted and
    dropped every Command of the new agent. Killed between goal 0 (reached at about 80 s) and
    goal 1 (about 126 s), the restarted vessel heads on for goal 1; before, it restarted at
    goal 0 again and its count ended at 0 of 3."""
    run = run_fleet(tmp_path / "run", "vessel_obstacles", "--duration", "140", "--seed", "1",
                    "--fault", 'kind="kill", process="agent-1", at=90, restart_after=1')
    assert run.proc.returncode == 0, run.proc.stderr
    (restart,) = [r for r in run.summary["restarts"] if r["process"] == "agent-1"]
    assert 91.0 <= restart["t"] < 91.15
    assert restart["rejoin_time_s"] is not None and 0 < restart["rejoin_time_s"] <= 2.0
    world = json.loads((run.run_dir / "stats" / "world.json").read_text())
    assert world["inbox_dropped"].get("cmd", 0) == 0
    assert world["left_at_stop"].get("control", 0) == 0
    goals = run.summary["goals"]
    assert goals["reached"] == 2, goals
    assert len(goals["times_s"]["1"]) == 2 and goals["times_s"]["1"][1] > restart["t"]
