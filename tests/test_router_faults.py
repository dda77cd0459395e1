"""Router faults (shoal/fleet/faults.py): a router is killed and always restarted, never frozen; the
router link is cut for a while; both need the topology that has them (exit 2, one line)."""

import pytest

from shoal.cli import main
from shoal.errors import ScenarioError
from shoal.fleet.faults import AGENT_WORLD_GRACE_S, Schedule, faults_from_scenario

SC = {"vehicles": [{"id": 1}, {"id": 2}],
      "restart": {"agent": True, "supervisor": True, "recorder": True, "bridge": True,
                  "delay_s": 2.0}}


def test_a_killed_router_is_restarted_after_its_wall_delay_and_a_cut_is_mended():
    faults = faults_from_scenario({**SC, "faults": [
        {"kind": "kill", "process": "router", "at": 10, "restart_after": 3},
        {"kind": "kill", "process": "router-2", "at": 20},
        {"kind": "router_link", "at": 30, "duration": 4}]})
    actions = Schedule(faults, SC).due(100)
    # no sim-time restart: the launcher restarts a router `delay` wall s after the kill
    assert [(a.t, a.what, a.process, a.delay) for a in actions] == [
        (10.0, "kill", "router", 3.0), (20.0, "kill", "router-2", 2.0),
        (30.0, "cut", "router-2", 0.0), (34.0, "mend", "router-2", 0.0)]


@pytest.mark.parametrize("table, message", [
    ({"kind": "freeze", "process": "router", "at": 1, "duration": 2},
     "faults[0].process: a router can be killed (and is restarted), not freeze"),
    ({"kind": "router_link", "at": 1}, "faults[0].duration: missing"),
    ({"kind": "router_link", "at": 1, "duration": 5},
     "faults[0].duration: a cut of 5 s ends the fleet"),
    ({"kind": "router_link", "at": 1, "duration": 0}, "faults[0].duration: must be positive"),
    ({"kind": "router_link", "at": 1, "duration": 2, "groups": [[1], [2]]},
     "faults[0].groups: unknown key for a router_link fault"),
])
def test_bad_router_faults_name_the_key(table, message):
    with pytest.raises(ScenarioError) as err:
        faults_from_scenario({**SC, "faults": [table]})
    assert str(err.value).startswith(message)


@pytest.mark.parametrize("args, message", [
    (["--fault", 'kind="kill", process="router", at=1'],
     "faults[0].process: no router in this run"),
    (["--router", "--fault", 'kind="kill", process="router-2", at=1'],
     "faults[0].process: no router-2 in this run"),
    (["--router", "--fault", 'kind="router_link", at=1, duration=2'],
     "faults[0].kind: router_link needs two routers"),
])
def test_router_faults_need_their_topology(args, message, capsys, tmp_path):
    code = main(["run", *args, "--out", str(tmp_path / "r"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count("\n") == 1


def test_the_outage_limit_is_the_agents_grace():
    from agents.process import WORLD_GONE_GRACE_S

    assert AGENT_WORLD_GRACE_S == WORLD_GONE_GRACE_S
