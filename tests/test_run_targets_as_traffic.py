"""`shoal run --mavlink URL --targets-as-traffic`: a ground station sees the target as AIS
traffic of the vehicle, not as a MAVLink system of its own (scenarios/mpf_auv.toml: one AUV,
one target; five processes)."""

from __future__ import annotations

import pytest
from fleet import SCENARIOS, reap, start_fleet

from shoal.cli import main
from shoal.runtime.transport import free_port

pytestmark = pytest.mark.e2e


def test_the_target_comes_as_ais_vessel_from_the_vehicle(tmp_path):
    pytest.importorskip("pymavlink")
    from pymavlink import mavutil

    import shoal.mavlink  # noqa: F401  (MAVLink 2 before pymavlink)

    port = free_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    out = tmp_path / "run"
    fleet = start_fleet(out, str(SCENARIOS / "mpf_auv.toml"), "--mavlink",
                        f"udpout:127.0.0.1:{port}", "--targets-as-traffic",
                        "--mode", "realtime", "--duration", "4")
    beats: set[int] = set()
    ais = []
    try:
        while fleet.poll() is None:  # what the ground station receives while the run lasts
            msg = gcs.recv_match(type=["HEARTBEAT", "AIS_VESSEL"], blocking=True, timeout=0.5)
            if msg is None:
                continue
            if msg.get_type() == "HEARTBEAT":
                beats.add(msg.get_srcSystem())
            else:
                ais.append(msg)
        _, stderr = fleet.communicate(timeout=60)
    finally:
        reap(fleet, out)
        gcs.close()
    assert fleet.returncode == 0, stderr
    assert beats == {1}  # the vehicle only: the target is no system
    assert ais and {(m.get_srcSystem(), m.name) for m in ais} == {(1, "TARGET 100")}


def test_targets_as_traffic_without_mavlink_is_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "--targets-as-traffic", "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["shoal run: --targets-as-traffic needs --mavlink URL (it is the MAVLink "
                   "bridge's)"]
    assert not (tmp_path / "runs").exists()
