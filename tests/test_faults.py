"""Fault schedules (shoal/fleet/faults.py): validation, link overrides, timed actions."""

import pytest

from shoal.cli import main
from shoal.errors import ScenarioError
from shoal.fleet.faults import Schedule, faults_from_scenario, link_overrides, parse_cli_fault

ROOT_SC = {"vehicles": [{"id": 1}, {"id": 2}, {"id": 3}],
           "restart": {"agent": True, "supervisor": False, "recorder": True, "bridge": True,
                       "delay_s": 2.0}}


def scenario(*faults):
    return {**ROOT_SC, "faults": list(faults)}


def test_kill_restarts_by_policy_and_freeze_continues():
    faults = faults_from_scenario(scenario(
        {"kind": "kill", "process": "agent-2", "at": 5.0},
        {"kind": "kill", "process": "supervisor", "at": 6.0},  # policy: no restart
        {"kind": "freeze", "process": "agent-3", "at": 1.0, "duration": 3.0},
        {"kind": "kill", "process": "recorder", "at": 2.0, "restart_after": 0.5}))
    sched = Schedule(faults, scenario())
    assert [(a.what, a.process) for a in sched.due(4.0)] == [
        ("stop", "agent-3"), ("kill", "recorder"), ("restart", "recorder"), ("cont", "agent-3")]
    assert sched.due(4.5) == []
    assert [(a.t, a.what) for a in sched.due(100)] == [(5.0, "kill"), (6.0, "kill"),
                                                        (7.0, "restart")]


def test_partition_and_target_link_become_overrides():
    faults = faults_from_scenario(scenario(
        {"kind": "partition", "at": 10, "duration": 5, "groups": [[1], [2, 3]]},
        {"kind": "target_link", "at": 20, "duration": 2, "vehicles": [3]},
        {"kind": "loss", "at": 0, "duration": 30,
         "loss": {"model": "gilbert_elliott", "rate": 0.3, "burst": 5}}))
    ov = link_overrides(faults)
    assert ov[0] == {"start": 10.0, "end": 15.0, "loss": {"model": "bernoulli", "p": 1.0},
                     "links": ["vehicle1->vehicle2", "vehicle1->vehicle3",
                               "vehicle2->vehicle1", "vehicle3->vehicle1"]}
    assert ov[1]["links"] == ["target*->vehicle3"] and ov[1]["end"] == 22.0
    assert ov[2]["links"] == ["*"] and ov[2]["loss"]["rate"] == 0.3


def test_cli_fault_is_an_inline_table():
    assert parse_cli_fault('kind="kill", process="agent-2", at=30') == {
        "kind": "kill", "process": "agent-2", "at": 30}
    with pytest.raises(ScenarioError, match="--fault"):
        parse_cli_fault("kind=kill at")


def test_bad_cli_fault_is_one_line_exit_2(capsys, tmp_path):
    code = main(["run", "--fault", 'kind="kill", process="agent-9", at=1',
                 "--out", str(tmp_path / "r"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "faults[0].process: no vehicle 9" in err and err.count("\n") == 1
