"""A vehicle's first ticks load no module: every import happens at start-up, before the world
starts the clock. A module loaded on a first message costs the main loop milliseconds inside a
tick on every agent at once (numpy.random on the first link took 7-10 ms: those ticks were
late in realtime; docs/performance.md "Real-time scheduling"). Each case runs in a fresh
interpreter, so that no other test has loaded the modules already."""

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = textwrap.dedent("""
    import sys, tempfile, types
    from collections import Counter
    from pathlib import Path

    from agents.process import Agent
    from agents.warmup import warm_up
    from proto import Keys, PathInfo, VehicleState, decode, encode
    from shoal import scenario as scenario_mod
    from shoal.runtime.series import SeriesLog

    sc = scenario_mod.load(sys.argv[1], features=False)
    keys = Keys("first-ticks")
    spill = Path(tempfile.mkdtemp())
    published = []
    node = types.SimpleNamespace(
        scenario=sc, incarnation=0, keys=keys, wait_timeouts=Counter(),
        counters=types.SimpleNamespace(reject=lambda *a: None),
        publish=lambda key, msg: published.append(encode(msg)),
        series_log=lambda: SeriesLog(spill / "agent"),
        stop=types.SimpleNamespace(is_set=lambda: False))
    vehicles = sc["vehicles"]
    vid = vehicles[0]["id"]
    agent = Agent(node, vid)
    warm_up(agent.controller, sc, vid)
    dt = 1.0 / sc["run"]["control_rate"]
    before = set(sys.modules)
    for tick in (0, 1, 2):
        for v in vehicles[1:]:  # every neighbour's PathInfo, through the decoder
            info = PathInfo(id=v["id"], t=tick * dt, gamma=0.0, gamma_dot=0.0,
                            pose=[float(x) for x in v["start"]], u=[0.0, 0.0], seq=tick + 1,
                            extra={})
            agent.on_path(keys.path(v["id"]), decode(encode(info), PathInfo))
        agent.step(VehicleState(id=vid, tick=tick, t=tick * dt,
                                pose=[float(x) for x in vehicles[0]["start"]], vel=[0.0, 0.0]))
    assert published, "the agent answered nothing"
    print(" ".join(sorted(set(sys.modules) - before)))
""")


@pytest.mark.parametrize("scenario", ["default", "mpf_auv", "cmpf_auv", "road_3way_6",
                                      "vessel_obstacles_sea", "cpf_star"])
def test_a_vehicles_first_ticks_load_no_module(scenario):
    path = ROOT / "scenarios" / f"{scenario}.toml"
    out = subprocess.run([sys.executable, "-c", SCRIPT, str(path)], capture_output=True,
                         text=True, timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "", f"loaded on the first ticks: {out.stdout.strip()}"
