"""Losing the router mid-run (`shoal run --router`, `kind="kill", process="router"`): the fleet
waits, reconnects to the restarted router and finishes; summary `outages` reports it and the
recording keeps everything the recorder received (docs/deployment.md, "Losing a router")."""

import json
from collections import Counter

import pytest
from fleet import SCENARIOS, run_fleet

from agents.process import WORLD_GONE_GRACE_S
from proto import decode
from shoal.results.recording import _raw_messages

pytestmark = pytest.mark.e2e

ROAD = str(SCENARIOS / "road_3way.toml")
RESTART_AFTER = 6  # wall s the router is away

def recorded_classes(run_dir):
    """Messages in run.mcap per key class, and the ticks of the recorded Clocks."""
    raw, _ = _raw_messages(run_dir / "run.mcap")
    counts = Counter(topic.rsplit("/", 1)[-1] for topic, _, _ in raw)
    ticks = {decode(data).tick for topic, _, data in raw if topic.endswith("/clock")}
    return counts, ticks

def test_lockstep_fleet_holds_while_the_router_is_away_and_finishes(tmp_path):
    # away longer than an agent's grace for a lost world: no router, so the agents wait
    assert RESTART_AFTER > WORLD_GONE_GRACE_S
    run = run_fleet(tmp_path / "run", ROAD, "--router", "--fault",
                    f'kind="kill", process="router", at=5, restart_after={RESTART_AFTER}')
    assert run.proc.returncode == 0, run.proc.stderr
    s = run.summary
    assert s["sim_time_s"] == 15.0  # the run completed
    [out] = s["outages"]
    assert out["kind"] == "router_kill" and out["process"] == "router"
    assert out["missing"] == []  # every process's token came back through the new router
    assert out["listening_s"] >= RESTART_AFTER and out["wall_s"] >= out["listening_s"]
    # lockstep: sim time held from the kill until the fleet was back (nothing moved unsteered)
    assert out["t_back"] == out["t"] and 5.0 <= out["t"] < 5.0 + 3 / 50
    assert s["failsafe"]["events"] == 0
    assert [(r["process"], r["incarnation"]) for r in s["restarts"]] == [("router", 1)]
    routers = [p for p in s["processes"] if p["role"] == "router"]
    assert [p["fault_killed"] for p in routers] == [True, False]
    assert routers[1]["exit_code"] == 0
    assert all(p["exit_code"] == 0 for p in s["processes"] if p["role"] != "router")
    assert s["safety"]["violations"] == 0  # the exact check of road_3way
    # everything the recorder received is in the file, on both sides of the outage
    counts, ticks = recorded_classes(run.run_dir)

    received = json.loads((run.run_dir / "stats" / "recorder.json").read_text())["received"]
    assert {k: counts[k] for k in received} == received
    k_out = round(out["t"] * 50)
    assert {k_out - 1, k_out, k_out + 1} <= ticks and max(ticks) == 750
