"""The target's vector-field law converges to its 60 m clockwise circle; MPF scenarios load."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from shoal.errors import ScenarioError
from shoal.net import links_from_scenario
from shoal.scenario import load
from simworld.target import CircleTarget, target_from_table

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"


@pytest.mark.parametrize("start", [[150.0, 40.0, 2.0], [5.0, -3.0, 0.0]])
def test_target_converges_to_its_clockwise_circle(start):
    tgt, pose, dt = CircleTarget(center=np.array([10.0, -5.0])), np.array(start), 0.1
    angles = []
    for _ in range(12000):
        v, w = tgt.command(pose)
        pose = pose + dt * np.array([v * np.cos(pose[2]), v * np.sin(pose[2]), w])
        r = pose[:2] - tgt.center
        angles.append(np.arctan2(r[1], r[0]))
    assert np.hypot(*(pose[:2] - tgt.center)) == pytest.approx(60.0, abs=0.5)
    turn = np.diff(np.unwrap(angles))[-1000:]
    assert np.all(turn < 0)  # clockwise
    assert -turn.mean() / dt * 60.0 == pytest.approx(0.5, rel=0.02)  # 0.5 m/s on the circle


@pytest.mark.parametrize("table, key", [({}, "targets[0].start"),
                                        ({"start": [0, 0], "radius": -1}, "targets[0].radius"),
                                        ({"start": [0, 0], "clockwise": "yes"},
                                         "targets[0].clockwise"),
                                        ({"start": [0, 0], "colour": 1}, "targets[0].colour")])
def test_bad_target_tables_are_scenario_errors(table, key):
    with pytest.raises(ScenarioError) as exc:
        target_from_table(table, "targets[0]")
    assert exc.value.key == key


@pytest.mark.parametrize("name, n", [("mpf_auv", 1), ("cmpf_auv", 3)])
def test_mpf_scenarios_load_with_every_controller(name, n):
    for ctrl in ("nominal", "fosm", "fosm-do"):
        s = load(SCENARIOS / f"{name}.toml", [f"controller.name={ctrl}"])
        assert [v["controller"] for v in s["vehicles"]] == [ctrl] * n
        assert s["world"]["current"] == [0.1, 0.1]
        assert links_from_scenario(s)["loss"] == {"model": "none"}
        target_from_table(s["targets"][0], "targets[0]")
