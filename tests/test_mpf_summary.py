"""summary.json MPF keys and `shoal compare` input handling, without a fleet."""

import subprocess

import numpy as np
import pytest
from fleet import ROOT, SCENARIOS, shoal_cmd

from shoal.commands.compare import aggregate, controller_sets
from shoal.results.summary import RunData, build_summary
from shoal.scenario import load


def _run_data(tmp_path, controllers):
    sc = load(SCENARIOS / "cmpf_auv.toml", [f'vehicles.{i}.controller="{c}"'
                                            for i, c in enumerate(controllers)])
    d = RunData(tmp_path, sc, [], 1.0, stats={"world": {"sim_time_s": 10.0}})
    t = np.arange(101) * 0.1
    for k, vid in enumerate((1, 2, 3)):
        override = (t < 2.0).astype(float)  # 2 s of turning override
        fixed = ((t >= 5) & (t < 8)).astype(float)  # 3 s with the target treated as fixed
        d.series[f"agent-{vid}"] = {
            "t": t, "u": np.column_stack([np.ones_like(t), np.zeros_like(t)]),
            "gamma": t + 0.5 * k, "v_mpf_error": np.where(t >= 5, 0.1 * vid, 9.0),
            "v_w_x": np.zeros_like(t), "v_w_y": np.zeros_like(t),
            "v_d_hat_x": np.full_like(t, 0.1), "v_d_hat_y": np.full_like(t, 0.1),
            "v_override": override, "v_target_fixed": fixed}
        d.stats[f"agent-{vid}"] = {"links": {f"target100->vehicle{vid}":
                                             {"sent": 10, "delivered": 7, "dropped": 3}}}
    return d


def test_mpf_keys_extend_the_vehicle_rows(tmp_path):
    s = build_summary(_run_data(tmp_path, ["fosm-do", "fosm", "nominal"]))
    rows = s["vehicles"]
    assert [r["id"] for r in rows] == [1, 2, 3]
    assert all("path_error_final" in r for r in rows)  # the runtime keys stay
    assert [r["mpf_error_steady_mean"] for r in rows] == pytest.approx([0.1, 0.2, 0.3])
    assert rows[0]["override_time_s"] == pytest.approx(2.0)
    assert rows[0]["target_fixed_time_s"] == pytest.approx(3.0)
    assert rows[0]["disturbance_estimate_error"] == pytest.approx(0.0, abs=1e-12)
    assert rows[1]["disturbance_estimate_error"] is None  # no DO
    assert rows[0]["chattering"] == {"v": 0.0, "omega": 0.0, "w": 0.0}  # constant commands
    assert s["coordination_error_max"] == pytest.approx(1.0)  # gamma offsets 0, 0.5, 1.0
    assert s["links"]["target100->vehicle2"] == {"sent": 10, "delivered": 7, "dropped": 3}


def test_non_mpf_vehicles_get_no_mpf_keys(tmp_path):
    d = _run_data(tmp_path, ["fosm", "pf", "pf"])
    s = build_summary(d)
    assert "mpf_error_steady_mean" in s["vehicles"][0]
    assert "mpf_error_steady_mean" not in s["vehicles"][1]
    assert s["coordination_error_max"] is None  # only one MPF vehicle


def test_compare_aggregates_over_vehicles(tmp_path):
    s = build_summary(_run_data(tmp_path, ["fosm-do"] * 3))
    r = aggregate(s)
    assert r["mpf_error_steady_mean"] == pytest.approx(0.2)
    assert r["coordination_error_max"] == pytest.approx(1.0)


def test_compare_forces_the_controller_on_every_vehicle():
    sc = load(SCENARIOS / "cmpf_auv.toml", ['vehicles.1.controller="nominal"'])
    forced = load(SCENARIOS / "cmpf_auv.toml", controller_sets(sc, "fosm"))
    assert [v["controller"] for v in forced["vehicles"]] == ["fosm"] * 3


@pytest.mark.parametrize("names", ["nominal,foo", "fosm,fosm", ","])
def test_compare_rejects_bad_controller_lists(names):
    proc = subprocess.run(shoal_cmd("compare", str(SCENARIOS / "mpf_auv.toml"),
                                    "--controllers", names), capture_output=True, text=True,
                          cwd=ROOT, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.startswith("shoal compare: --controllers:")
    assert len(proc.stderr.strip().splitlines()) == 1

