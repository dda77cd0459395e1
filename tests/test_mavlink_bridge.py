"""The bridge against a pymavlink ground-station socket, fed from an in-process bus."""

from __future__ import annotations

import time

import pytest

import shoal.mavlink  # noqa: F401  (MAVLink 2 before pymavlink)
from proto import Clock, FleetControl, Keys, VehicleState, decode, encode
from shoal.mavlink.bridge import MavlinkBridge
from shoal.mavlink.geo import DEFAULT_ORIGIN, local_from_geodetic
from shoal.mavlink.systems import systems_from_scenario
from shoal.transport import MemoryBus, free_port

from pymavlink import mavutil  # isort: skip

mav = mavutil.mavlink
SCENARIO = {"vehicles": [{"id": 1, "type": "auv"}, {"id": 2, "type": "vessel", "sysid": 20}]}


@pytest.fixture
def rig():
    port = free_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                     source_component=190)
    bus = MemoryBus()
    bridge = MavlinkBridge(bus, "r1", systems_from_scenario(SCENARIO),
                           f"udpout:127.0.0.1:{port}", DEFAULT_ORIGIN)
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
    bus.publish(keys.clock, encode(Clock(tick=3, t=0.3, dt=0.1, states=[
        VehicleState(id=1, tick=3, t=0.3, pose=[10.0, 20.0, 0.0], vel=[1.0, 0.0]),
        VehicleState(id=2, tick=3, t=0.3, pose=[-30.0, 5.0, 1.0], vel=[0.0, 0.0])])))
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
