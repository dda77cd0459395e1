"""Two routers, as two hosts would have (`shoal run --routers 2`): the fleet split between
`router` and `router-2`, each with its own dictionary and access control; the same lockstep
results as one router; a cut of the link between them (`kind="router_link"`) that the two
halves ride out (docs/deployment.md, "Two routers")."""

import json

import pytest
from fleet import SCENARIOS, run_fleet

from shoal.fleet.security import acl_config, fleet_users

ROAD = str(SCENARIOS / "road_3way.toml")


def results(s):
    """What a lockstep run computes (not what depends on wall time: progress Clocks, timing)."""
    return {"sim_time_s": s["sim_time_s"], "vehicles": s["vehicles"],
            "min_separation_m": s["min_separation_m"], "failsafe": s["failsafe"],
            "qp": {k: s["qp"][k] for k in ("solves", "infeasible", "fallbacks")},
            "safety": {k: s["safety"][k] for k in ("violations", "min_clearance_m",
                                                   "barrier_min")},
            "published": {k: s["messages"]["by_class"]["published"][k]
                          for k in ("clock", "cmd", "path")},
            "rejoin_time_s": s["rejoin_time_s"]}


def test_router_2_may_speak_only_for_the_vehicles_behind_it():
    near = [u for u in fleet_users([1, 2, 3], bridge=False) if u != "agent-3"]
    acl = acl_config("r", near, [("router-2", {"usernames": ["router-2"]}, ["agent-3"])])
    rules = {r["id"]: r for r in acl["rules"]}
    assert rules["put-router-2"]["key_exprs"] == ["shoal/r/events", "shoal/r/vehicle/3/cmd",
                                                  "shoal/r/vehicle/3/path"]
    assert rules["token-router-2"]["key_exprs"] == ["shoal/r/alive/agent/3"]
    subject = next(s for s in acl["subjects"] if s["id"] == "router-router-2")
    assert subject["usernames"] == ["router-2"]
    # forwarded to and declared through the other router like any fleet user
    assert "router-router-2" in acl["policies"][0]["subjects"]
    assert not any(s.get("usernames") == ["agent-3"] for s in acl["subjects"])


@pytest.mark.e2e
def test_two_routers_give_the_results_of_one(tmp_path):
    one = run_fleet(tmp_path / "one", ROAD, "--router", "--seed", "7", "--duration", "8")
    two = run_fleet(tmp_path / "two", ROAD, "--routers", "2", "--seed", "7", "--duration", "8")
    for run in (one, two):
        assert run.proc.returncode == 0, run.proc.stderr
        # a lockstep wait that timed out would make the runs differ for that reason alone
        assert run.summary["lockstep"]["wait_timeouts_total"] == 0
    homes = {(p["role"], p["id"]): p.get("router") for p in two.summary["processes"]}
    assert homes == {("router", 0): None, ("router", 2): None, ("world", 0): "router",
                     ("recorder", 0): "router", ("supervisor", 0): "router",
                     ("agent", 1): "router", ("agent", 2): "router-2"}
    assert results(two.summary) == results(one.summary)
    # each router its own users: router-2 admits agent-2 only, the router not agent-2
    creds = two.run_dir / "credentials"
    assert [ln.split(":")[0] for ln in (creds / "dictionary-2").read_text().split()] == \
        ["agent-2"]
    assert "agent-2" not in [ln.split(":")[0] for ln in (creds / "dictionary").read_text()
                             .split()]
    acl2 = json.loads((two.run_dir / "acl-2.json").read_text())
    assert {s["id"] for s in acl2["subjects"]} == {"fleet", "user-agent-2", "router-router"}


@pytest.mark.e2e
def test_a_cut_router_link_fails_the_far_half_safe_and_it_rejoins(tmp_path):
    run = run_fleet(tmp_path / "run", ROAD, "--routers", "2",
                    "--fault", 'kind="router_link", at=4, duration=2')
    assert run.proc.returncode == 0, run.proc.stderr
    s = run.summary
    assert s["sim_time_s"] == 15.0
    [out] = s["outages"]
    assert out["kind"] == "router_link" and out["missing"] == []
    assert out["t"] >= 4.0 and out["t_back"] >= 6.0  # mended at 6, back once reconnected
    # vehicle 2 (behind router-2) had no commands from the cut until it rejoined: the world's
    # failsafe; vehicle 1 (the world's side) was commanded throughout
    ticks = s["failsafe"]["ticks"]
    assert ticks["1"] == 0 and ticks["2"] >= round((out["t_back"] - out["t"]) * 50) - 1
    rejoins = json.loads((run.run_dir / "stats" / "world.json").read_text())["rejoins"]
    assert [r["id"] for r in rejoins] == [2] and rejoins[0]["t_applied"] >= 6.0
    assert s["safety"]["violations"] == 0  # the exact check of road_3way
    assert all(p["exit_code"] == 0 for p in s["processes"])
