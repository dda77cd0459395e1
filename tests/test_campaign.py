"""`shoal faults` campaigns (shoal/fleet/campaign.py, docs/faults.md "Campaigns")."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from shoal.fleet.campaign import (
    CAMPAIGN_KEYS,
    fold,
    plan_run,
    recovery_times,
    table_row,
    totals_line,
)

ROOT = Path(__file__).resolve().parents[1]


def test_a_seed_plans_the_same_faults_and_another_seed_others():
    assert plan_run(7, [1, 2, 3], 200.0) == plan_run(7, [1, 2, 3], 200.0)
    plans = {tuple(plan_run(s, [1, 2, 3], 200.0)) for s in range(10)}
    assert len(plans) == 10
    kill, sup, loss = plan_run(7, [1, 2, 3], 200.0)
    assert 'kind="kill"' in kill and "restart_after=" in kill
    assert 'process="supervisor"' in sup
    assert "gilbert_elliott" in loss and "rate=0.3" in loss


def _row(**kw):
    base = {"crash_unexpected": False, "violations": 0, "min_clearance_m": 1.0, "restarts": 2,
            "rejoin_time_s": [0.1], "deadlock": False, "malformed_dropped": 0,
            "sim_time_s": 200.0}
    return {**base, **kw}


def test_fold_sums_counts_and_takes_the_worst_of_each_run():
    rows = [_row(violations=2, min_clearance_m=0.3, rejoin_time_s=[0.4, 1.5]),
            _row(crash_unexpected=True, deadlock=True, malformed_dropped=5, min_clearance_m=None),
            _row(violations=None, coordination_recovery_s={"below_s": 1.0, "settled_s": 30.0,
                                                           "stays_below_s": 90.0})]
    out = fold(rows)
    assert out["runs"] == 3 and out["violations"] == 2 and out["min_clearance_m"] == 0.3
    assert out["violations_unchecked_runs"] == 1
    assert out["crashes_unexpected"] == 1 and out["deadlocks"] == 1
    assert out["restarts"] == 6 and out["rejoin_time_s_max"] == 1.5
    assert out["malformed_dropped"] == 5 and out["coordination_recovery_s_max"] == 30.0


def test_a_campaign_without_the_exact_check_reports_no_violation_count():
    """Runs without the world's exact check have violations null: the campaign says null
    (table: n/a), not 0."""
    rows = [_row(exit_code=0, violations=None, min_clearance_m=None) for _ in range(3)]
    out = fold(rows)
    assert out["violations"] is None and out["violations_unchecked_runs"] == 3
    assert out["min_clearance_m"] is None
    line = table_row(0, 5, rows[0]).split()
    assert line[3] == "n/a" and line[4] == "n/a"  # viol, clear_m
    assert "violations=n/a" in totals_line(out).split()
    assert "violations_unchecked_runs=3" in totals_line(out).split()
    checked = fold([_row(exit_code=0), _row(exit_code=0, violations=None)])
    assert checked["violations"] == 0 and checked["violations_unchecked_runs"] == 1


def test_a_cpf_campaign_counts_the_runs_that_came_inside_the_safety_distance():
    """CPF runs have no exact check; their safety is D_s between vehicles and between virtual
    points (summary `cpf`): a run below D_s in either counts, as do fallbacks, missed goals
    and crossing deadlocks."""
    cpf = {"cpf_safety_distance_m": 1.0, "cpf_deadlock": False, "violations": None,
           "min_clearance_m": None, "fallbacks": 0, "goals_reached": None, "goals_total": None}
    rows = [_row(**cpf, cpf_min_vehicle_distance_m=1.02, cpf_min_virtual_point_distance_m=1.01),
            _row(**{**cpf, "fallbacks": 9}, cpf_min_vehicle_distance_m=1.03,
                 cpf_min_virtual_point_distance_m=0.99),
            _row(**{**cpf, "cpf_deadlock": True}, cpf_min_vehicle_distance_m=0.47,
                 cpf_min_virtual_point_distance_m=1.01)]
    out = fold(rows)
    assert out["cpf_distance_violations"] == 2 and out["cpf_deadlocks"] == 1
    assert out["cpf_min_vehicle_distance_m"] == 0.47
    assert out["cpf_min_virtual_point_distance_m"] == 0.99
    assert out["fallbacks"] == 9 and out["goals_missed_runs"] is None
    line = table_row(1, 1, {**rows[1], "exit_code": 0}).split()
    assert line[-4] == "9" and line[-2] == "1.030" and line[-1] == "0.990"
    road = fold([_row(fallbacks=0, goals_reached=6, goals_total=6),
                 _row(fallbacks=3, goals_reached=4, goals_total=6)])
    assert road["goals_missed_runs"] == 1 and road["fallbacks"] == 3
    assert road["cpf_distance_violations"] is None and road["cpf_deadlocks"] is None


def test_a_run_whose_coordination_never_recovers_counts_its_whole_remainder():
    rows = [_row(coordination_recovery_s={"below_s": None, "settled_s": None,
                                          "stays_below_s": 140.0}),
            _row(coordination_recovery_s={"below_s": 0.5, "settled_s": 20.0,
                                          "stays_below_s": 20.0})]
    assert fold(rows)["coordination_recovery_s_max"] == 200.0
    assert fold([_row()])["coordination_recovery_s_max"] is None  # nothing coordinated


def test_recovery_is_when_the_error_settles_below_4_m_not_its_first_dip():
    t = np.round(100.0 + 0.1 * np.arange(2000), 6)  # ticks as the agents log them
    err = np.full(t.shape, 10.0)
    err[(t >= 101.0) & (t < 102.0)] = 1.0  # a dip right after the restart (the re-init)
    err[t >= 125.0] = 1.0  # settled 25 s after the restart ...
    err[(t >= 250.0) & (t < 252.0)] = 6.0  # ... and a loss burst much later
    rec = recovery_times(t, err, 100.0)
    assert rec["below_s"] == pytest.approx(1.0)
    assert rec["settled_s"] == pytest.approx(25.0)
    assert rec["stays_below_s"] == pytest.approx(151.9)
    assert recovery_times(t, np.full(t.shape, 9.0), 100.0)["settled_s"] is None


@pytest.mark.e2e
def test_a_short_campaign_through_real_processes_writes_every_key(tmp_path):
    out = tmp_path / "camp"
    proc = subprocess.run(
        [sys.executable, "-m", "shoal", "faults", str(ROOT / "scenarios" / "cmpf_auv.toml"),
         "--runs", "2", "--seed", "5", "--duration", "60", "--out", str(out)],
        capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    camp = json.loads((out / "campaign.json").read_text())
    assert set(CAMPAIGN_KEYS) <= set(camp) and len(camp["per_run"]) == camp["runs"] == 2
    assert camp["crashes_unexpected"] == 0 and camp["deadlocks"] == 0
    assert camp["violations"] is None and camp["violations_unchecked_runs"] == 2  # no check
    assert "violations=n/a" in proc.stdout.split()
    assert camp["restarts"] == 4  # one agent and the supervisor, each run
    assert camp["rejoin_time_s_max"] is not None and camp["rejoin_time_s_max"] <= 2.0
    for row in camp["per_run"]:
        assert row["exit_code"] == 0 and row["sim_time_s"] == pytest.approx(60.0, abs=0.2)
        assert [f["process"] for f in row["faults"] if f["action"] == "kill"][1] == "supervisor"
        assert row["coordination_recovery_s"] is not None
    assert "campaign.json" in proc.stdout
