"""Scenario files: defaults, --set, and one clear message (file, key, reason) for bad input."""

import subprocess
import sys

import pytest
from fleet import ROOT, SCENARIOS

from shoal import scenario
from shoal.errors import ScenarioError

GOOD = """
[run]
duration = 10.0
[[vehicles]]
id = 1
start = [0.0, 0.0]
path = { kind = "circle", center = [0.0, 0.0], radius = 5.0 }
"""


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_defaults_and_set_overrides(tmp_path):
    sc = scenario.load(write(tmp_path, GOOD), ["world.current=[0.1, 0.2]", "run.seed=7",
                                               "vehicles.0.params.v_d=0.5"])
    assert sc["world"]["current"] == [0.1, 0.2]
    assert sc["run"]["seed"] == 7 and sc["run"]["control_rate"] == 10.0
    assert sc["vehicles"][0]["start"] == [0.0, 0.0, 0.0]
    assert sc["vehicles"][0]["params"]["v_d"] == 0.5
    assert sc["name"] == "s"


def test_resolved_scenario_round_trips_through_dump(tmp_path):
    sc = scenario.load(SCENARIOS / "default.toml")
    scenario.dump(sc, tmp_path / "resolved.toml")
    assert scenario.load(tmp_path / "resolved.toml") == sc


BAD = [
    ("[run\nduration = 1", "(syntax)"),
    (GOOD.replace("duration = 10.0", "duration = -1.0"), "run.duration: must be positive"),
    (GOOD.replace("duration = 10.0", 'duration = "long"'), "run.duration: expected a number"),
    (GOOD.replace("[run]", "[run]\nspeed = 3"), "run.speed: unknown key"),
    (GOOD + "\n[wrld]\ncurrent = [0, 0]\n", "wrld: unknown key"),
    (GOOD.replace("start = [0.0, 0.0]", 'start = "origin"'), "vehicles[0].start"),
    (GOOD.replace("radius = 5.0", "radius = -5.0"), "vehicles[0].path"),
    (GOOD.replace("id = 1", "id = 0"), "vehicles[0].id"),
    (GOOD + GOOD.split("[run]\nduration = 10.0")[1], "vehicles[1].id: duplicate"),
    ("[run]\nduration = 5.0\n", "vehicles: at least one"),
    (GOOD.replace('kind = "circle"', 'kind = "spiral"'), "vehicles[0].path.kind"),
]


@pytest.mark.parametrize("text,needle", [b for b in BAD if b[1]], ids=lambda x: str(x)[:30])
def test_bad_files_name_file_key_and_reason(tmp_path, text, needle):
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as exc:
        scenario.load(path)
    assert str(path) in str(exc.value) and needle in str(exc.value)


def test_unknown_controller_is_named(tmp_path):
    path = write(tmp_path, GOOD.replace("[[vehicles]]", '[[vehicles]]\ncontroller = "warp"'))
    with pytest.raises(ScenarioError, match=r"vehicles\[0\]\.controller: unknown controller"):
        scenario.load(path)


def test_bad_set_is_reported(tmp_path):
    with pytest.raises(ScenarioError, match="--set takes key=value"):
        scenario.load(write(tmp_path, GOOD), ["world.current"])
    with pytest.raises(ScenarioError, match="index 5 out of range"):
        scenario.load(write(tmp_path, GOOD), ["vehicles.5.id=3"])


def test_shoal_run_with_a_bad_file_prints_one_line_and_exits_2(tmp_path):
    path = write(tmp_path, GOOD.replace("duration = 10.0", "duration = -1.0"))
    proc = subprocess.run([sys.executable, "-m", "shoal", "run", str(path), "--out",
                           str(tmp_path / "out")], capture_output=True, text=True, cwd=ROOT,
                          timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert str(path) in lines[0] and "run.duration" in lines[0] and "positive" in lines[0]
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read"):
        scenario.load(tmp_path / "nope.toml")
