"""An unpaced flood (fleet/fuzz.py `flood`) of valid-looking and malformed messages on every key
a fleet user may put on, into a live 2-vehicle fleet: the lockstep ticks keep completing, the
fleet stops on SIGINT with every process exiting 0 and writing its counters, and every message
that reached a process is accounted (used or counted as dropped)."""

import json
import signal

import pytest
from fleet import SCENARIOS, fleet_session, run_info, start_fleet, wait_for

from proto import Keys, key_class
from shoal.fleet.fuzz import (
    accounts,
    clock_ticks,
    flood,
    flood_pool,
    flood_targets,
    path_listeners,
    subscriptions,
    two_vehicle_scenario,
)
from shoal.fleet.launcher import STOP_GRACE_S
from shoal.runtime.transport import _matches
from shoal.scenario import load

pytestmark = pytest.mark.e2e

FLOOD_S = 8.0  # wall s of flood: a bounded size for CI (benchmarks/flood.py: 60 s)
RATE = 14_000.0  # messages/s at most, the full-size flood's rate


def test_flood_is_survived_counted_and_stopped(tmp_path):
    scenario = two_vehicle_scenario(SCENARIOS / "default.toml", tmp_path / "flood2.toml")
    sc = load(scenario)
    ids = [v["id"] for v in sc["vehicles"]]
    assert path_listeners(sc) == 0  # the PF agents hear no PathInfo
    out = tmp_path / "run"
    proc = start_fleet(out, str(scenario), "--duration", "100000", "--seed", "4")
    info = run_info(out)
    keys = Keys(info["run_id"])
    bus = fleet_session(info, ids)
    try:
        ticks: list[int] = []
        bus.subscribe(keys.clock, clock_ticks(ticks))
        wait_for(lambda: len(ticks) > 20, "the fleet to be under way")
        before = ticks[-1]
        targets = flood_targets(keys, ids, bool(sc["priorities"]))
        result = flood(bus.publish, flood_pool(targets, ids, seed=4), FLOOD_S, RATE)
        during = ticks[-1]
        # the ticks go on after the flood too (every tick waits for both vehicles' commands)
        wait_for(lambda: ticks[-1] > during + 20, "the fleet to keep ticking after the flood")
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=6 * STOP_GRACE_S)
    finally:
        bus.close()
    assert proc.returncode == 130, stderr  # interrupted, results written
    assert during > before  # lockstep ticks completed during the flood
    s = json.loads((out / "summary.json").read_text())
    assert all(p["exit_code"] == 0 for p in s["processes"]), s["processes"]  # none killed
    world = json.loads((out / "stats" / "world.json").read_text())
    assert world["lockstep_timeouts"] == 0 and world["failsafe_events"] == 0
    acc = accounts(out / "stats")
    assert set(acc) == {"world", "recorder", "supervisor", "agent-1", "agent-2"}
    honest: dict[str, int] = {}
    for a in acc.values():
        for cls, n in a["published"].items():
            honest[cls] = honest.get(cls, 0) + n
    for name, a in acc.items():
        assert a["balanced"], (name, a["by_class"])  # every arrival used or counted dropped
        arrived = a["by_class"]["arrived"]
        sent: dict[str, int] = {}  # flood messages sent on the keys it subscribes to, by class
        for expr in subscriptions(keys, bool(sc["priorities"]), False, ids)[name.split("-")[0]]:
            cls = key_class(expr)
            sent[cls] = sent.get(cls, 0) + sum(n for key, n in result["sent"].items()
                                               if _matches(expr, key))
        for cls, n in sent.items():
            # the flood reached it, and nothing was counted that was not sent (what Zenoh lost
            # on the way never reached a callback: not countable here, docs/faults.md)
            assert 0 < arrived.get(cls, 0) <= n + honest.get(cls, 0), \
                (name, cls, n, arrived.get(cls), honest.get(cls))
        assert a["rejected"] > 0 or name in ("recorder", "supervisor")  # valid-looking refused
