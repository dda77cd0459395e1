"""The bridge against a pymavlink ground-station socket, fed from an in-process bus."""

from __future__ import annotations

import math
import struct
import time

import pytest

import shoal.mavlink  # noqa: F401  (MAVLink 2 before pymavlink)
from proto import Clock, FleetControl, Keys, TickRecord, VehicleState, decode, encode
from shoal.mavlink.bridge import MavlinkBridge
from shoal.mavlink.geo import DEFAULT_ORIGIN, local_from_geodetic
from shoal.mavlink.systems import systems_from_scenario
from shoal.runtime.transport import MemoryBus, free_port

from pymavlink import mavutil  # isort: skip

mav = mavutil.mavlink
SCENARIO = {"controller": {"name": "pf", "v_d": 1.0, "kp": [0.5, 0.25]},
            "vehicles": [{"id": 1, "type": "auv", "start": [12.0, -3.0, 0.0],
                          "path": {"kind": "circle", "center": [0.0, 0.0], "radius": 10.0}},
                         {"id": 2, "type": "vessel", "sysid": 20, "controller": "fosm-do",
                          "params": {"v_d": 2.0}}]}


@pytest.fixture
def rig():
    port = free_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                     source_component=190)
    bus = MemoryBus()
    bridge = MavlinkBridge(bus, "r1", systems_from_scenario(SCENARIO),
                           f"udpout:127.0.0.1:{port}", DEFAULT_ORIGIN, scenario=SCENARIO)
    bridge.start()
    yield bus, bridge, gcs
    bridge.close()
    gcs.close()


def recv_until(gcs, pred, timeout=3.0, between=None):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if between:
            between()
        msg = gcs.recv_match(blocking=True, timeout=0.05)
        if msg is not None and pred(msg):
            return msg
    raise AssertionError("expected MAVLink message did not arrive")


def test_each_vehicle_is_its_own_system_with_position(rig):
    bus, bridge, gcs = rig
    keys = Keys("r1")
    clock = encode(Clock(tick=3, t=0.3, dt=0.1, states=[
        VehicleState(id=1, tick=3, t=0.3, pose=[10.0, 20.0, 0.0], vel=[1.0, 0.0]),
        VehicleState(id=2, tick=3, t=0.3, pose=[-30.0, 5.0, 1.0], vel=[0.0, 0.0])]))
    bus.publish(keys.record, encode(TickRecord(tick=3, t=0.3, keys=[keys.clock],
                                               payloads=[clock])))
    bridge.send_heartbeats()
    bridge.send_telemetry()
    beats, pos = {}, {}
    while len(beats) < 2 or len(pos) < 2:
        msg = recv_until(gcs, lambda m: m.get_type() in ("HEARTBEAT", "GLOBAL_POSITION_INT"))
        target = beats if msg.get_type() == "HEARTBEAT" else pos
        target[msg.get_srcSystem()] = msg
    assert {k: (m.type, m.autopilot) for k, m in beats.items()} == {
        1: (mav.MAV_TYPE_SUBMARINE, mav.MAV_AUTOPILOT_GENERIC),
        20: (mav.MAV_TYPE_SURFACE_BOAT, mav.MAV_AUTOPILOT_GENERIC)}
    assert beats[1].system_status == mav.MAV_STATE_ACTIVE
    assert local_from_geodetic(pos[20].lat / 1e7, pos[20].lon / 1e7, DEFAULT_ORIGIN) == \
        pytest.approx((-30.0, 5.0), abs=0.02)  # degE7 is about 1 cm


def test_pause_continue_publishes_fleet_control_and_acks(rig):
    bus, bridge, gcs = rig
    bridge.send_heartbeats()  # gives the ground station an address to answer to
    recv_until(gcs, lambda m: m.get_type() == "HEARTBEAT")
    gcs.write(b"\xfd\x09garbage that is not mavlink\x00\xff")
    gcs.mav.param_request_list_send(20, 1)
    for param1, action in ((0, "pause"), (1, "resume")):
        gcs.mav.command_long_send(20, 1, mav.MAV_CMD_DO_PAUSE_CONTINUE, 0, param1,
                                  0, 0, 0, 0, 0, 0)
        ack = recv_until(gcs, lambda m: m.get_type() == "COMMAND_ACK", between=bridge.poll)
        assert (ack.get_srcSystem(), ack.command, ack.result) == (
            20, mav.MAV_CMD_DO_PAUSE_CONTINUE, mav.MAV_RESULT_ACCEPTED)
        controls = [decode(p) for k, p in bus.published if k == Keys("r1").control]
        assert controls[-1] == FleetControl(action=action, source="mavlink")
        assert bridge.paused is (action == "pause")
    gcs.mav.command_long_send(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    ack = recv_until(gcs, lambda m: m.get_type() == "COMMAND_ACK", between=bridge.poll)
    assert (ack.get_srcSystem(), ack.result) == (1, mav.MAV_RESULT_UNSUPPORTED)
    assert len([k for k, _ in bus.published if k == Keys("r1").control]) == 2


def test_parameters_mission_and_ftp_are_answered_by_the_addressed_system(rig):
    bus, bridge, gcs = rig
    bridge.send_heartbeats()
    recv_until(gcs, lambda m: m.get_type() == "HEARTBEAT")
    gcs.mav.param_request_list_send(20, 1)
    params = {}
    while len(params) < 5:
        msg = recv_until(gcs, lambda m: m.get_type() == "PARAM_VALUE", between=bridge.poll)
        assert msg.get_srcSystem() == 20
        params[msg.param_id] = (msg.param_value, msg.param_index, msg.param_count)
    # the controller's defaults with the vehicle's own params over them, grouped by its name
    assert params == {"SYSID_THISMAV": (20.0, 0, 5), "SHOAL_ID": (2.0, 1, 5),
                      "FOSMDO_KP_1": (0.5, 2, 5), "FOSMDO_KP_2": (0.25, 3, 5),
                      "FOSMDO_V_D": (2.0, 4, 5)}
    gcs.mav.param_request_read_send(1, 1, b"PF_KP_2", -1)
    msg = recv_until(gcs, lambda m: m.get_type() == "PARAM_VALUE", between=bridge.poll)
    assert (msg.get_srcSystem(), msg.param_id, msg.param_value) == (1, "PF_KP_2", 0.25)
    gcs.mav.param_set_send(1, 1, b"PF_V_D", 9.0, mav.MAV_PARAM_TYPE_REAL32)
    msg = recv_until(gcs, lambda m: m.get_type() == "PARAM_VALUE", between=bridge.poll)
    assert (msg.param_id, msg.param_value) == ("PF_V_D", 1.0)  # read-only: the value stays

    gcs.mav.mission_request_list_send(1, 1)
    count = recv_until(gcs, lambda m: m.get_type() == "MISSION_COUNT", between=bridge.poll)
    assert (count.get_srcSystem(), count.count) == (1, 24)
    radii = []
    for seq in range(count.count):
        gcs.mav.mission_request_int_send(1, 1, seq)
        item = recv_until(gcs, lambda m: m.get_type() == "MISSION_ITEM_INT", between=bridge.poll)
        assert (item.seq, item.command, item.frame) == (
            seq, mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_FRAME_GLOBAL_INT)
        x, y = local_from_geodetic(item.x / 1e7, item.y / 1e7, DEFAULT_ORIGIN)
        radii.append(math.hypot(x, y))
    assert radii == pytest.approx([10.0] * 24, abs=0.02)  # on the circle, to degE7
    gcs.mav.mission_request_list_send(20, 1)  # vehicle 2 has no path
    count = recv_until(gcs, lambda m: m.get_type() == "MISSION_COUNT", between=bridge.poll)
    assert (count.get_srcSystem(), count.count) == (20, 0)

    # FTP open of a parameter file: refused at once (NAK FileNotFound), echoing the session
    request = struct.pack("<HBBBBBBI", 7, 3, 4, 4, 0, 0, 0, 0) + b"@PARAM/param.pck"
    gcs.mav.file_transfer_protocol_send(0, 1, 1, list(request.ljust(251, b"\0")))
    reply = recv_until(gcs, lambda m: m.get_type() == "FILE_TRANSFER_PROTOCOL",
                       between=bridge.poll)
    seq, session, opcode, size, req_opcode = struct.unpack_from("<HBBBB", bytes(reply.payload))
    assert (seq, session, opcode, size, req_opcode, reply.payload[12]) == (8, 3, 129, 1, 4, 10)


def test_home_position_gps_and_hud(rig):
    bus, bridge, gcs = rig
    keys = Keys("r1")
    clock = encode(Clock(tick=1, t=0.1, dt=0.1, states=[
        VehicleState(id=1, tick=1, t=0.1, pose=[10.0, 20.0, 0.0], vel=[2.0, 0.0])]))
    bus.publish(keys.record, encode(TickRecord(tick=1, t=0.1, keys=[keys.clock],
                                               payloads=[clock])))
    bridge.send_heartbeats()
    bridge.send_telemetry()
    got = {}
    while len(got) < 3:
        msg = recv_until(gcs, lambda m: m.get_srcSystem() == 1 and m.get_type() in (
            "HOME_POSITION", "GPS_RAW_INT", "VFR_HUD"))
        got[msg.get_type()] = msg
    home = got["HOME_POSITION"]
    assert local_from_geodetic(home.latitude / 1e7, home.longitude / 1e7, DEFAULT_ORIGIN) == \
        pytest.approx((12.0, -3.0), abs=0.02)  # the scenario's start
    gps = got["GPS_RAW_INT"]
    assert local_from_geodetic(gps.lat / 1e7, gps.lon / 1e7, DEFAULT_ORIGIN) == \
        pytest.approx((10.0, 20.0), abs=0.02)
    assert (gps.fix_type, gps.vel, gps.cog) == (mav.GPS_FIX_TYPE_3D_FIX, 200, 9000)  # east
    assert (got["VFR_HUD"].groundspeed, got["VFR_HUD"].heading) == (2.0, 90)


def test_targets_as_traffic_are_ais_vessels_not_systems():
    from proto import TargetState

    port = free_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    scenario = {**SCENARIO, "targets": [{"id": 1, "start": [0.0, 0.0, 0.0]}]}
    bus = MemoryBus()
    bridge = MavlinkBridge(bus, "r1", systems_from_scenario(scenario),
                           f"udpout:127.0.0.1:{port}", DEFAULT_ORIGIN, scenario=scenario,
                           targets_as_traffic=True)
    try:
        bridge.start()
        keys = Keys("r1")
        for t, x in ((0.0, 100.0), (1.0, 101.0)):  # 1 m/s east, heading east
            clock = encode(Clock(tick=int(t * 10), t=t, dt=0.1, targets=[
                TargetState(id=1, t=t, pose=[x, 50.0, 0.0])]))
            bus.publish(keys.record, encode(TickRecord(tick=int(t * 10), t=t, keys=[keys.clock],
                                                       payloads=[clock])))
        bridge.send_heartbeats()
        ais = recv_until(gcs, lambda m: m.get_type() == "AIS_VESSEL")
        assert [s.sysid for s in bridge.systems] == [1, 20]  # the target is no system
        assert (ais.get_srcSystem(), ais.MMSI, ais.name) == (1, 101, "TARGET 1")
        assert local_from_geodetic(ais.lat / 1e7, ais.lon / 1e7, DEFAULT_ORIGIN) == \
            pytest.approx((101.0, 50.0), abs=0.02)
        assert (ais.COG, ais.heading, ais.velocity) == (9000, 9000, 100)
    finally:
        bridge.close()
        gcs.close()


def test_bridge_mavlink_attach_errors_are_one_line(tmp_path, capsys):
    from shoal.cli import main

    assert main(["bridge", "mavlink", "--run-dir", str(tmp_path)]) == 1
    assert capsys.readouterr().err.strip() == (
        f"shoal bridge: {tmp_path / 'run.json'}: no such file (is a fleet running in "
        f"{tmp_path}? `shoal run` writes it once the fleet listens)")
    assert main(["bridge", "mavlink"]) == 1
    assert "give --run-dir RUN_DIR" in capsys.readouterr().err


def test_requested_home_and_autopilot_version_follow_the_ack(rig):
    bus, bridge, gcs = rig
    bridge.send_heartbeats()
    recv_until(gcs, lambda m: m.get_type() == "HEARTBEAT")
    gcs.mav.command_long_send(1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0,
                              mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    ack = recv_until(gcs, lambda m: m.get_type() == "COMMAND_ACK", between=bridge.poll)
    assert (ack.get_srcSystem(), ack.result) == (1, mav.MAV_RESULT_ACCEPTED)
    version = recv_until(gcs, lambda m: m.get_type() == "AUTOPILOT_VERSION", between=bridge.poll)
    assert version.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert not version.capabilities & mav.MAV_PROTOCOL_CAPABILITY_FTP  # a GCS need not try FTP
    gcs.mav.command_long_send(1, 1, mav.MAV_CMD_GET_HOME_POSITION, 0, 0, 0, 0, 0, 0, 0, 0)
    home = recv_until(gcs, lambda m: m.get_type() == "HOME_POSITION", between=bridge.poll)
    assert local_from_geodetic(home.latitude / 1e7, home.longitude / 1e7, DEFAULT_ORIGIN) == \
        pytest.approx((12.0, -3.0), abs=0.02)
    gcs.mav.command_long_send(1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0,
                              mav.MAVLINK_MSG_ID_BATTERY_STATUS, 0, 0, 0, 0, 0, 0)
    ack = recv_until(gcs, lambda m: m.get_type() == "COMMAND_ACK", between=bridge.poll)
    assert ack.result == mav.MAV_RESULT_UNSUPPORTED


def test_a_bridge_behind_shows_the_newest_pose_and_counts_the_skipped_ticks(rig):
    bus, bridge, gcs = rig
    keys = Keys("r1")
    for tick in range(30):  # 30 ticks arrive while the bridge's loop is busy elsewhere
        t = tick / 10
        clock = encode(Clock(tick=tick, t=t, dt=0.1, states=[
            VehicleState(id=1, tick=tick, t=t, pose=[float(tick), 0.0, 0.0], vel=[1.0, 0.0])]))
        bus.publish(keys.record, encode(TickRecord(tick=tick, t=t, keys=[keys.clock],
                                                   payloads=[clock])))
    bridge.send_telemetry()
    pos = recv_until(gcs, lambda m: m.get_type() == "GLOBAL_POSITION_INT")
    assert local_from_geodetic(pos.lat / 1e7, pos.lon / 1e7, DEFAULT_ORIGIN) == \
        pytest.approx((29.0, 0.0), abs=0.02)
    assert pos.time_boot_ms == 2900
    assert bridge.skipped == 10  # all but the newest MAX_BEHIND = 20
