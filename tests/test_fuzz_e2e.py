"""The live fuzzer against a running fleet: nothing crashes, every bad message is counted."""

import json

import pytest
from fleet import SCENARIOS, fleet_session, run_info, start_fleet, stop_fleet, wait_for

from proto import Keys
from shoal.fleet.fuzz import clock_ticks, fleet_targets, fuzz, path_listeners, two_vehicle_scenario
from shoal.scenario import load

pytestmark = pytest.mark.e2e

PER_KEY = 200


def test_live_fuzzing_of_every_key_is_counted_and_harmless(tmp_path):
    out = tmp_path / "run"
    scenario = two_vehicle_scenario(SCENARIOS / "default.toml", tmp_path / "fuzz2.toml")
    proc = start_fleet(out, str(scenario), "--duration", "100000", "--seed", "2")
    try:
        info = run_info(out)
        sc = load(scenario)
        keys = Keys(info["run_id"])
        targets = fleet_targets(keys, [v["id"] for v in sc["vehicles"]], path_listeners(sc),
                                    bool(sc["priorities"]))
        bus = fleet_session(info, [v["id"] for v in sc["vehicles"]])
        ticks: list[int] = []
        bus.subscribe(keys.clock, clock_ticks(ticks))
        wait_for(lambda: len(ticks) > 20, "the fleet to be under way")
        result = fuzz(bus.publish, targets, PER_KEY, seed=5)
        after = ticks[-1]
        # past the convergence of the default scenario (its own test: steady error < 0.2)
        wait_for(lambda: ticks[-1] > max(after + 50, 500), "the fleet to keep ticking",
                 timeout=120)
        stderr = stop_fleet(bus, info["run_id"], proc)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr
    s = json.loads((out / "summary.json").read_text())
    assert all(p["exit_code"] == 0 for p in s["processes"])
    assert s["messages"]["malformed_dropped"] == result["expected_drops"]
    # valid traffic unaffected: every command in time (no failsafe), vehicles on their paths
    assert s["failsafe"]["events"] == 0
    assert all(v["path_error_final"] < 0.2 for v in s["vehicles"])
