"""The world's exact safety check in its own process (simworld/check_worker.py) finds what the
inline check finds: same violations, minima and events, for the same substeps."""

from __future__ import annotations

import numpy as np
import pytest

from shoal.scenario import load
from simworld.check_worker import CheckWorker
from simworld.safety import SafetyMonitor
from tests.fleet import SCENARIOS


def _substeps(n_vehicles: int, ticks: int, seed: int) -> list[list[tuple[float, np.ndarray]]]:
    """Random walks of the vehicles across the road_3way_6 junction: they meet each other and
    the kerbs, so every class of the check has work and some pairs overlap."""
    rng = np.random.default_rng(seed)
    poses = np.c_[rng.uniform(-12, 12, (n_vehicles, 2)), rng.uniform(-np.pi, np.pi, n_vehicles)]
    out = []
    for k in range(ticks):
        tick = []
        for s in range(2):
            poses = poses + rng.normal(0, [0.4, 0.4, 0.1], poses.shape)
            poses[:, :2] = np.clip(poses[:, :2], -15, 15)
            tick.append((0.02 * k + 0.01 * (s + 1), poses.copy()))
        out.append(tick)
    return out


@pytest.mark.parametrize("idle", [False, True], ids=["lockstep", "realtime"])
def test_the_check_in_its_own_process_reports_what_the_inline_check_reports(idle: bool) -> None:
    scenario = load(SCENARIOS / "road_3way_6.toml")
    ticks = _substeps(len(scenario["vehicles"]), 150, seed=3)
    inline = SafetyMonitor(scenario)
    worker = CheckWorker(scenario, idle=idle)
    for tick in ticks:
        for t, poses in tick:
            inline.check(t, poses)
        worker.check([(t, poses, None, 0.0) for t, poses in tick])
    out = worker.summary(timeout=60.0)
    assert out is not None
    lag = out.pop("check_lag_max_s")
    assert lag > 0
    expected = inline.summary()
    assert expected["violations"] > 0 and expected["min_clearance_by_class"]["lane"] is not None
    assert out == expected
    assert not worker.proc.is_alive()


def test_a_check_process_that_died_gives_no_summary_and_does_not_hang_the_world() -> None:
    scenario = load(SCENARIOS / "road_3way_6.toml")
    worker = CheckWorker(scenario, idle=True)
    worker.check(_substeps(len(scenario["vehicles"]), 1, seed=0)[0])
    worker.proc.kill()
    worker.proc.join()
    for tick in _substeps(len(scenario["vehicles"]), 50, seed=1):  # writes to a dead pipe
        worker.check([(t, poses, None, 0.0) for t, poses in tick])
    assert worker.summary(timeout=5.0) is None
