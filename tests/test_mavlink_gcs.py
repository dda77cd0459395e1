"""A real ground station (MAVProxy, headless) against the `shoal bridge mavlink` process.

First test: the fleet is faked by this test, a Zenoh peer publishing the world's TickRecords
(a Clock with the VehicleStates of 3 vehicles and a TargetState on known trajectories).
MAVProxy must detect every system with its sysid and type, its telemetry log must hold the
published positions to 1 m, and MAV_CMD_DO_PAUSE_CONTINUE sent by a pymavlink client through
MAVProxy must reach the fleet as FleetControl pause/resume.

Second test: a real fleet (`shoal run`, realtime), the bridge attached with --run-dir, MAVProxy
driven at its prompt to fetch every vehicle's parameters and mission.
"""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import threading
import time

import pytest
from fleet import ROOT, SCENARIOS, run_info, shoal_cmd, start_fleet
from fleet import wait_for as fleet_wait_for
from mavproxy import INSTALL, MAVPROXY, start_mavproxy

import shoal.mavlink  # noqa: F401  (MAVLink 2 before pymavlink)
from proto import Clock, FleetControl, Keys, TargetState, TickRecord, VehicleState, decode, encode
from shoal.mavlink.geo import DEFAULT_ORIGIN, Origin, local_from_geodetic
from shoal.runtime.transport import ZenohBus, ZenohOptions, free_port

from pymavlink import mavutil  # isort: skip

mav = mavutil.mavlink
pytestmark = [pytest.mark.e2e,
              pytest.mark.skipif(not MAVPROXY.exists(), reason=f"MAVProxy missing: {INSTALL}")]

SCENARIO = """
name = "gcs"
[run]
duration = 60.0
[controller]
name = "pf"
[[vehicles]]
id = 1
type = "auv"
start = [0.0, 0.0, 0.0]
path = { kind = "circle", center = [0.0, 0.0], radius = 10.0 }
[[vehicles]]
id = 2
type = "vessel"
sysid = 42
start = [0.0, 0.0, 0.0]
path = { kind = "circle", center = [0.0, 0.0], radius = 10.0 }
[[vehicles]]
id = 3
type = "road"
start = [0.0, 0.0, 0.0]
path = { kind = "circle", center = [0.0, 0.0], radius = 10.0 }
[[targets]]
id = 1
start = [0.0, 0.0, 0.0]
"""
SYSTEMS = {1: mav.MAV_TYPE_SUBMARINE, 42: mav.MAV_TYPE_SURFACE_BOAT,
           3: mav.MAV_TYPE_GROUND_ROVER, 101: mav.MAV_TYPE_SURFACE_BOAT}
VEHICLE_OF = {1: 1, 42: 2, 3: 3}


def pose(vid: int, t: float) -> list[float]:
    """Known trajectory of vehicle `vid` (target: vid 0): a straight line at 0.5 m/s."""
    x0, y0, psi = {1: (100.0, -40.0, 0.3), 2: (-250.0, 60.0, 2.0), 3: (30.0, 500.0, -1.0),
                   0: (800.0, 800.0, 1.2)}[vid]
    return [x0 + 0.5 * t * math.cos(psi), y0 + 0.5 * t * math.sin(psi), psi]


def wait_for(cond, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def test_mavproxy_sees_every_vehicle_and_pauses_the_fleet(tmp_path):
    run = "gcs1"
    keys = Keys(run)
    (tmp_path / "scenario.toml").write_text(SCENARIO)
    zport, gport, cport = free_port(), free_port(), free_port()
    bus = ZenohBus(ZenohOptions(mode="peer", listen=[f"tcp/127.0.0.1:{zport}"]))
    controls: list[FleetControl] = []
    bus.subscribe(keys.control, lambda k, p: controls.append(decode(p)))
    stop = threading.Event()

    def publish() -> None:
        tick = 0
        while not stop.is_set():
            t = tick * 0.1
            states = [VehicleState(id=vid, tick=tick, t=t, pose=pose(vid, t), vel=[0.5, 0.0])
                      for vid in (1, 2, 3)]
            targets = [TargetState(id=1, t=t, pose=pose(0, t))] if tick % 10 == 0 else []
            clock = encode(Clock(tick=tick, t=t, dt=0.1, states=states, targets=targets))
            bus.publish(keys.record, encode(TickRecord(tick=tick, t=t, keys=[keys.clock],
                                                       payloads=[clock])))
            tick += 1
            stop.wait(0.05)

    mavproxy, lines = start_mavproxy(tmp_path, gport, cport)
    bridge = subprocess.Popen(
        [sys.executable, "-m", "shoal", "bridge", "mavlink", "--out",
         f"udpout:127.0.0.1:{gport}", "--rate", "10", "--run", run,
         "--scenario", str(tmp_path / "scenario.toml"), "--zenoh-mode", "peer",
         "--connect", f"tcp/127.0.0.1:{zport}"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    publisher = threading.Thread(target=publish, daemon=True)
    publisher.start()
    gcs = None
    try:
        def detected() -> set[int]:
            return {int(m) for m in re.findall(r"Detected vehicle (\d+):1", "".join(lines))}
        wait_for(lambda: detected() >= set(SYSTEMS), 30, f"MAVProxy to detect {set(SYSTEMS)}")

        gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{cport}", source_system=250)
        for param1, action in ((0, "pause"), (1, "resume")):
            acks = []
            deadline = time.monotonic() + 15
            while not acks and time.monotonic() < deadline:
                gcs.mav.command_long_send(42, 1, mav.MAV_CMD_DO_PAUSE_CONTINUE, 0, param1,
                                          0, 0, 0, 0, 0, 0)
                ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
                if ack is not None and ack.target_system == 250:
                    acks.append(ack)
            assert acks, "no COMMAND_ACK through MAVProxy"
            assert (acks[0].get_srcSystem(), acks[0].result) == (42, mav.MAV_RESULT_ACCEPTED)
            wait_for(lambda a=action: any(c.action == a for c in controls), 5,
                     f"FleetControl {action}")
        assert {c.action for c in controls} == {"pause", "resume"}
        assert all(c.source == "mavlink" for c in controls)
    finally:
        stop.set()
        if gcs is not None:
            gcs.close()
        os.killpg(mavproxy.pid, signal.SIGTERM)
        mavproxy.wait(10)
        bridge.send_signal(signal.SIGTERM)
        bridge_out = bridge.communicate(timeout=10)[0]
        bus.close()
    assert bridge.returncode == 0, bridge_out

    log = mavutil.mavlink_connection(str(tmp_path / "mav.tlog"))
    types: dict[int, set[int]] = {}
    errors: list[float] = []
    positioned: set[int] = set()
    while (msg := log.recv_match()) is not None:
        src = msg.get_srcSystem()
        if msg.get_type() == "HEARTBEAT" and src in SYSTEMS:
            types.setdefault(src, set()).add(msg.type)
        if msg.get_type() == "GLOBAL_POSITION_INT" and src in SYSTEMS:
            want = pose(VEHICLE_OF.get(src, 0), msg.time_boot_ms / 1000.0)
            got = local_from_geodetic(msg.lat / 1e7, msg.lon / 1e7, DEFAULT_ORIGIN)
            errors.append(math.hypot(got[0] - want[0], got[1] - want[1]))
            positioned.add(src)
            assert msg.hdg == round(math.degrees(math.pi / 2 - want[2]) * 100) % 36000
    assert types == {sysid: {t} for sysid, t in SYSTEMS.items()}
    assert positioned == set(SYSTEMS)
    print(f"{len(errors)} positions, max error {max(errors):.4f} m")
    assert max(errors) < 1.0


FLEET_S = 20.0  # realtime sim s: MAVProxy's start and both vehicles' fetches fit in it
ORIGIN = Origin(38.7, -9.1)


def two_vehicles(tmp) -> tuple[str, dict[int, tuple[list[float], float]]]:
    """default.toml without its third vehicle (world, recorder, supervisor, 2 agents and the
    bridge: the 6 processes a test may start here); with each vehicle's circle."""
    text = (SCENARIOS / "default.toml").read_text()
    path = tmp / "two.toml"
    path.write_text(text[:text.index("[[vehicles]]\nid = 3")])
    return str(path), {1: ([0.0, 0.0], 10.0), 2: ([-20.0, 20.0], 8.0)}


def test_mavproxy_fetches_every_vehicles_parameters_and_mission_from_an_attached_bridge(
        tmp_path):
    scenario, circles = two_vehicles(tmp_path)
    out = tmp_path / "run"
    fleet = start_fleet(out, scenario, "--mode", "realtime", "--duration", str(FLEET_S),
                        "--origin", "38.7,-9.1")
    gport = free_port()
    mavproxy = bridge = None
    try:
        run_info(out)  # the fleet listens: attach from what `shoal run` wrote
        bridge = subprocess.Popen(
            shoal_cmd("bridge", "mavlink", "--run-dir", str(out), "--out",
                      f"udpout:127.0.0.1:{gport}"),
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        # then the ground station, as a user opens it on a running fleet (one opened before
        # any vehicle exists times out its own first FTP request: nobody to answer it)
        fleet_wait_for(lambda: bridge.stdout.readline().startswith("shoal bridge mavlink"),
                       "the bridge to start", 30)
        mavproxy, lines = start_mavproxy(tmp_path, gport, interactive=True)

        def text() -> str:
            return "".join(lines)

        fleet_wait_for(lambda: {"1", "2"} <= set(re.findall(r"Detected vehicle (\d+):1",
                                                            text())),
                       "MAVProxy to detect vehicles 1 and 2", 30)
        for n, sysid in enumerate(sorted(circles), start=1):
            mavproxy.stdin.write(f"vehicle {sysid}\nparam fetch\nwp list\n")
            mavproxy.stdin.flush()
            fleet_wait_for(lambda n=n: len(re.findall(r"Received \d+ parameters", text())) >= n
                           and len(re.findall(r"Saved \d+ waypoints", text())) >= n,
                           f"vehicle {sysid}'s parameters and mission", 15)
        fleet_out, fleet_err = fleet.communicate(timeout=120)
    finally:
        if mavproxy is not None:
            mavproxy.stdin.close()  # end of its input, as ctrl-D at the prompt: it quits
            if mavproxy.poll() is None:
                os.killpg(mavproxy.pid, signal.SIGTERM)
                mavproxy.wait(10)
        if bridge is not None:
            bridge.send_signal(signal.SIGTERM)
            bridge_out = bridge.communicate(timeout=30)[0]
        if fleet.poll() is None:
            fleet.send_signal(signal.SIGINT)
            fleet.communicate(timeout=60)
    log = text()
    assert fleet.returncode == 0, fleet_err
    assert bridge.returncode == 0, bridge_out
    assert "timed out" not in log, log
    # MAVProxy's loss check re-requests what is missing once a period passes without a
    # MISSION_ITEM (it does not count MISSION_ITEM_INT): it may fire, but must find nothing lost
    assert set(re.findall(r"re-requesting waypoints \[(.*)\]", log)) <= {""}, log
    assert "Requested parameter list (ftp)" in log  # FTP tried first, refused, then the list

    params = {}
    for count, fname in re.findall(r"Saved (\d+) parameters to (\S+)", log):
        values = dict(line.split()[:2] for line in (tmp_path / fname).read_text().splitlines()
                      if line.strip() and not line.startswith("#"))
        params[int(float(values["SYSID_THISMAV"]))] = values
        assert len(values) == int(count)
    assert {s: (float(p["SHOAL_ID"]), float(p["PF_V_D"])) for s, p in params.items()} == {
        1: (1.0, 1.0), 2: (2.0, 1.0)}  # default.toml: the pf controller, v_d = 1

    missions = re.findall(r"Saved (\d+) waypoints to (\S+)", log)
    assert len(missions) == 2
    for count, fname in missions:
        rows = [line.split("\t") for line in (tmp_path / fname).read_text().splitlines()[1:]]
        assert len(rows) == int(count) == 24
        # each mission is its vehicle's circle: every waypoint at the radius from the center
        sysid = 1 if fname.endswith("way.txt") else int(fname.rsplit("_", 1)[1].split(".")[0])
        (cx, cy), radius = circles[sysid]
        # the file has 6 decimals of a degree: each coordinate off by at most half of 1e-6 deg
        m, n = ORIGIN.radii()
        tol = math.hypot(m, n * math.cos(math.radians(ORIGIN.lat))) * math.radians(0.5e-6)
        for row in rows:
            x, y = local_from_geodetic(float(row[8]), float(row[9]), ORIGIN)
            assert abs(math.hypot(x - cx, y - cy) - radius) <= tol
