"""summary.json `lockstep.wait_timeouts`: every bounded wait that timed out, without a fleet."""

import json

from fleet import SCENARIOS

from shoal.results.summary import RunData, build_summary
from shoal.scenario import load


def _summary(tmp_path, log):
    (tmp_path / "faults.json").write_text(json.dumps({"planned": [], "log": log}))
    sc = load(SCENARIOS / "cmpf_auv.toml")
    d = RunData(tmp_path, sc, [], 1.0, stats={
        "world": {"sim_time_s": 10.0, "wait_timeouts": {"commands": 2}},
        "agent-1": {"wait_timeouts": {"paths": 3, "peers": 1}},
        "agent-2": {"wait_timeouts": {}}})
    return build_summary(d)["lockstep"]


def test_expired_restart_waits_of_the_launcher_are_counted_with_the_processes_waits(tmp_path):
    log = [{"t": 5.0, "action": "restart", "process": "agent-2", "incarnation": 1},
           {"t": 5.0, "action": "up_retry", "process": "agent-2", "incarnation": 2},
           {"t": 5.0, "action": "up_timeout", "process": "agent-2", "incarnation": 2},
           {"t": 9.0, "action": "restart", "process": "agent-3", "incarnation": 1},
           {"t": 9.0, "action": "up", "process": "agent-3", "incarnation": 1}]
    waits = _summary(tmp_path, log)
    assert waits["wait_timeouts"] == {"world": {"commands": 2},
                                      "agent-1": {"paths": 3, "peers": 1},
                                      "launcher": {"restart_up": 2}}
    assert waits["wait_timeouts_total"] == 8


def test_a_run_whose_restarts_came_up_in_time_has_no_launcher_entry(tmp_path):
    log = [{"t": 9.0, "action": "restart", "process": "agent-3", "incarnation": 1},
           {"t": 9.0, "action": "up", "process": "agent-3", "incarnation": 1}]
    assert "launcher" not in _summary(tmp_path, log)["wait_timeouts"]
