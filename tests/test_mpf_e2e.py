"""Moving path following end to end: `shoal compare` and `shoal run` through real
processes over Zenoh. Three fleets: the three controllers on mpf_auv, cmpf_auv with 30% bursty
loss on every link, and mpf_auv with a 30 s target-link outage."""

import json
import subprocess

import numpy as np
import pytest
from fleet import ROOT, SCENARIOS, run_fleet, shoal_cmd

pytestmark = pytest.mark.e2e

CURRENT = np.array([0.1, 0.1])  # the scenarios' world.current
COMPARE_S = 80.0  # steady window 40-80 s; error and DO (20 s rise time) settle by about 25 s
OUTAGE = (40.0, 70.0)
TIMEOUT_S = 10.0  # controller.target_timeout of the scenarios
RADIUS = 25.0  # the followers' circle in the target frame
EPS_X = 1.0  # controller.eps[0], m: the offset point's distance ahead


def _series(run_dir, name):
    with np.load(run_dir / "series" / f"{name}.npz") as z:
        return {k: z[k] for k in z.files}


@pytest.fixture(scope="module")
def compare(tmp_path_factory):
    out = tmp_path_factory.mktemp("compare") / "cmp"
    proc = subprocess.run(shoal_cmd("compare", str(SCENARIOS / "mpf_auv.toml"),
                                    "--controllers", "nominal,fosm,fosm-do", "--seed", "1",
                                    "--duration", str(COMPARE_S), "--out", str(out)),
                          capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    return out, proc.stdout, json.loads((out / "compare.json").read_text())


def test_compare_writes_every_key_for_each_controller(compare):
    out, stdout, doc = compare
    ctrl = doc["controllers"]
    assert list(ctrl) == ["nominal", "fosm", "fosm-do"]
    for name, r in ctrl.items():
        assert set(r) == {"mpf_error_steady_mean", "mpf_error_steady_max", "chattering",
                          "effort", "disturbance_estimate_error", "coordination_error_max"}
        assert r["coordination_error_max"] is None  # one vehicle
        assert name in stdout  # the printed table has a row per controller
    assert ctrl["nominal"]["disturbance_estimate_error"] is None
    assert ctrl["fosm"]["disturbance_estimate_error"] is None
    assert (out / "mpf_error.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_each_run_used_its_own_controller(compare):
    out, _, _ = compare
    for name in ("nominal", "fosm", "fosm-do"):
        s = _series(out / name, "agent-1")
        assert (np.abs(s["v_w_x"]).max() > 0) == (name != "nominal")  # sliding term
        assert (np.abs(s["v_d_hat_x"]).max() > 0) == (name == "fosm-do")  # observer
        assert json.loads((out / name / "summary.json").read_text())["seed"] == 1


def test_steady_error_orders_nominal_fosm_fosm_do(compare):
    ctrl = compare[2]["controllers"]
    means = [ctrl[n]["mpf_error_steady_mean"] for n in ("nominal", "fosm", "fosm-do")]
    assert means[0] > means[1] > means[2]


def test_do_estimates_the_current_within_20_percent(compare):
    out, _, doc = compare
    err = doc["controllers"]["fosm-do"]["disturbance_estimate_error"]
    assert err < 0.2 * np.linalg.norm(CURRENT)
    s = _series(out / "fosm-do", "agent-1")
    steady = s["t"] >= COMPARE_S / 2
    d_hat = np.array([s["v_d_hat_x"][steady].mean(), s["v_d_hat_y"][steady].mean()])
    assert np.linalg.norm(d_hat - CURRENT) < 0.2 * np.linalg.norm(CURRENT)


@pytest.fixture(scope="module")
def cmpf_lossy(tmp_path_factory):
    run = run_fleet(tmp_path_factory.mktemp("cmpf") / "run", str(SCENARIOS / "cmpf_auv.toml"),
                    "--duration", "100", "--seed", "2",
                    "--set", 'network.loss={model="gilbert_elliott", rate=0.3, burst=4}')
    assert run.proc.returncode == 0, run.proc.stderr
    return run


def test_cmpf_coordination_stays_bounded_under_bursty_loss(cmpf_lossy):
    s = cmpf_lossy.summary
    assert s["coordination_error_max"] < 4.0  # the bound for the lossless 1 Hz case
    assert [v["id"] for v in s["vehicles"]] == [1, 2, 3]
    for v in s["vehicles"]:
        assert v["mpf_error_steady_mean"] < 1.0


def test_cmpf_link_counters_show_the_drops(cmpf_lossy):
    links = cmpf_lossy.summary["links"]
    expected = {f"vehicle{j}->vehicle{i}" for i in (1, 2, 3) for j in (1, 2, 3) if i != j}
    expected |= {f"target100->vehicle{i}" for i in (1, 2, 3)}
    assert set(links) == expected
    for c in links.values():
        assert c["sent"] == c["delivered"] + c["dropped"] and c["sent"] >= 100
        assert c["dropped"] > 0
    sent = sum(c["sent"] for c in links.values())
    dropped = sum(c["dropped"] for c in links.values())
    assert 0.15 < dropped / sent < 0.45  # long-run rate 0.3, bursts of 4 messages


@pytest.fixture(scope="module")
def outage(tmp_path_factory):
    start, end = OUTAGE
    run = run_fleet(tmp_path_factory.mktemp("outage") / "run", str(SCENARIOS / "mpf_auv.toml"),
                    "--duration", "120", "--seed", "2", "--set",
                    f'network.overrides=[{{start={start}, end={end}, links=["target*"], '
                    f'loss={{model="bernoulli", p=1.0}}}}]')
    assert run.proc.returncode == 0, run.proc.stderr
    return run


def test_outage_treats_the_target_as_fixed_after_the_timeout(outage):
    start, end = OUTAGE
    v = outage.summary["vehicles"][0]
    # fixed from (last report + timeout) until the first report after the outage (1 Hz)
    assert v["target_fixed_time_s"] == pytest.approx(end - start - TIMEOUT_S, abs=1.5)
    link = outage.summary["links"]["target100->vehicle1"]
    assert link["dropped"] == pytest.approx(end - start, abs=1)


def test_outage_holds_the_circle_around_the_last_target_position(outage):
    start, end = OUTAGE
    a, w = _series(outage.run_dir, "agent-1"), _series(outage.run_dir, "world")
    held = (a["t"] >= start + TIMEOUT_S + 1) & (a["t"] < end)
    assert a["v_target_fixed"][held].min() == 1
    est = np.column_stack([a["v_target_est_x"], a["v_target_est_y"]])[held]
    assert np.ptp(est, axis=0).max() == 0  # the estimate is frozen ...
    assert np.array_equal(w["t"][: len(a["t"])], a["t"])  # both sampled at the control ticks
    pose = w["pose"][: len(a["t"])][held]
    true_target = pose[:, 3:5]
    assert np.hypot(*(true_target[-1] - est[-1])) > 3  # ... while the real target moved on
    radius = np.hypot(*(pose[:, :2] - est).T)
    assert np.abs(radius - RADIUS).max() < 1.0  # the follower circles the frozen position
    assert a["v_mpf_error"][held].max() < 0.5


def test_outage_recovers_after_reports_return(outage):
    start, end = OUTAGE
    a = _series(outage.run_dir, "agent-1")
    t, e = a["t"], a["v_mpf_error"]
    assert e[(t >= end) & (t < end + 5)].max() > EPS_X  # the estimate jumps to the real target
    after = e[t >= end + 20]
    assert after.max() < EPS_X  # back on the circle ...
    assert after.mean() < e[(t >= 25) & (t < start)].max()  # ... in the pre-outage error band
    assert a["v_target_fixed"][t >= end + 5].max() == 0
