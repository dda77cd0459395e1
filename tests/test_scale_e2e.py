"""Large fleets through real processes: 30 PF vehicles and 50 cooperative-MPF AUVs (1 Hz
consensus over a ring) run in lockstep, every vehicle answering every tick, each agent in its
own process, every process exiting cleanly."""

from __future__ import annotations

import numpy as np
import pytest
from fleet import SCENARIOS, run_fleet

SECONDS = 5.0  # sim s: 50 ticks at 10 Hz, 5 consensus rounds


@pytest.mark.e2e
@pytest.mark.parametrize("scenario,vehicles", [("circles_30", 30), ("cmpf_auv_50", 50)])
def test_large_fleet_answers_every_tick(tmp_path, scenario, vehicles):
    run = run_fleet(tmp_path / "run", str(SCENARIOS / f"{scenario}.toml"), "--duration",
                    str(SECONDS), timeout=600)
    assert run.proc.returncode == 0, run.proc.stderr
    s = run.summary
    agents = [p for p in s["processes"] if p["role"] == "agent"]
    assert len(agents) == vehicles and all(p["exit_code"] == 0 for p in s["processes"])
    assert s["sim_time_s"] == pytest.approx(SECONDS)
    # in lockstep a late command is a timed-out wait: both are counted, and none happened
    assert s["deadline"]["late_commands_total"] == 0
    assert s["failsafe"]["events"] == 0
    for vid in range(1, vehicles + 1):
        series = np.load(run.run_dir / "series" / f"agent-{vid}.npz")
        assert len(series["t"]) == round(SECONDS * 10) + 1  # one command per tick
        assert np.all(np.isfinite(series["u"]))
    assert s["memory"]["agent_max_rss_mb"] is not None
    if scenario.startswith("cmpf"):  # the ring consensus ran: each AUV heard two neighbours
        links = s["links"]
        heard = {name for name, c in links.items() if name.startswith("vehicle")
                 and c["delivered"] > 0}
        assert len(heard) == 2 * vehicles
