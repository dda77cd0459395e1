"""Pure MAVLink conversions and message building (no sockets)."""

from __future__ import annotations

import math

import pytest

import shoal.mavlink  # noqa: F401  (selects MAVLink 2 before pymavlink is imported)
from proto import Diagnostics, PathInfo, VehicleState
from shoal.errors import ScenarioError, ShoalError
from shoal.mavlink.commands import command_result
from shoal.mavlink.geo import (
    DEFAULT_ORIGIN,
    Origin,
    geodetic_from_local,
    heading_cdeg,
    local_from_geodetic,
    parse_origin,
    yaw_ned,
)
from shoal.mavlink.systems import System, systems_from_scenario
from shoal.mavlink.telemetry import Track, system_status, telemetry, update

from pymavlink import mavutil  # isort: skip

mav = mavutil.mavlink


def deg_lat_m(phi: float) -> float:
    """Length of one degree of latitude (standard WGS84 series), independent of geo.py."""
    p = math.radians(phi)
    return 111132.954 - 559.822 * math.cos(2 * p) + 1.175 * math.cos(4 * p)


def deg_lon_m(phi: float) -> float:
    p = math.radians(phi)
    return 111412.84 * math.cos(p) - 93.5 * math.cos(3 * p) + 0.118 * math.cos(5 * p)


def test_offsets_north_and_east_have_the_right_length_at_leixoes():
    o = DEFAULT_ORIGIN
    lat, lon = geodetic_from_local(0.0, 1000.0, o)
    assert lon == pytest.approx(o.lon, abs=1e-12)
    assert (lat - o.lat) * deg_lat_m(o.lat) == pytest.approx(1000, abs=0.1)
    lat, lon = geodetic_from_local(1000.0, 0.0, o)
    assert lat == o.lat
    assert (lon - o.lon) * deg_lon_m(o.lat) == pytest.approx(1000, abs=0.1)


def test_local_geodetic_round_trip_and_west_is_negative_longitude():
    origin = Origin(-33.9, 151.2)
    for x, y in [(0, 0), (-2500.0, 1234.5), (4000.0, -3000.0)]:
        lat, lon = geodetic_from_local(x, y, origin)
        assert local_from_geodetic(lat, lon, origin) == pytest.approx((x, y), abs=1e-6)
    assert DEFAULT_ORIGIN.lon < 0


def test_origin_parsing_rejects_bad_text():
    assert parse_origin("41.185,-8.704") == Origin(41.185, -8.704)
    for bad in ("41.185", "north,west", "95,0", "1,2,3,4"):
        with pytest.raises(ShoalError):
            parse_origin(bad)


@pytest.mark.parametrize("psi,cdeg", [(0.0, 9000), (math.pi / 2, 0), (math.pi, 27000),
                                      (-math.pi / 2, 18000), (math.pi / 4, 4500)])
def test_heading_east_ccw_becomes_compass_cdeg(psi, cdeg):
    assert heading_cdeg(psi) == cdeg
    assert math.degrees(yaw_ned(psi)) % 360 == pytest.approx(cdeg / 100)


def test_every_vehicle_and_target_is_a_system_with_its_type():
    scenario = {"vehicles": [{"id": 1, "type": "auv"}, {"id": 2, "type": "vessel", "sysid": 42},
                             {"id": 3, "type": "road", "model": "integrator"}],
                "targets": [{"id": 1}]}
    systems = systems_from_scenario(scenario)
    assert [(s.kind, s.sysid, s.mav_type) for s in systems] == [
        ("vehicle", 1, mav.MAV_TYPE_SUBMARINE), ("vehicle", 42, mav.MAV_TYPE_SURFACE_BOAT),
        ("vehicle", 3, mav.MAV_TYPE_GROUND_ROVER), ("target", 101, mav.MAV_TYPE_SURFACE_BOAT)]
    with pytest.raises(ScenarioError, match="share MAVLink system id 5"):
        systems_from_scenario({"vehicles": [{"id": 1, "sysid": 5}, {"id": 5}]})
    with pytest.raises(ScenarioError, match="1..254"):
        systems_from_scenario({"vehicles": [{"id": 300}]})


def test_telemetry_of_a_unicycle_heading_north():
    system = System(7, "vehicle", 1, mav.MAV_TYPE_SUBMARINE)
    track = Track()
    assert telemetry(system, track, DEFAULT_ORIGIN) == []
    update(track, VehicleState(id=1, tick=12, t=1.25, pose=[100.0, -50.0, math.pi / 2],
                               vel=[1.5, 0.1]), now=0.0)
    update(track, Diagnostics(id=1, tick=12, t=1.25, values={"path_error": 0.75}), now=0.0)
    update(track, PathInfo(id=1, t=1.2, gamma=3.5, gamma_dot=0.1, pose=[0, 0, 0], u=[0, 0]),
           now=0.0)
    msgs = {m.get_type() + getattr(m, "name", ""): m for m in telemetry(system, track,
                                                                         DEFAULT_ORIGIN)}
    gpi = msgs["GLOBAL_POSITION_INT"]
    lat, lon = geodetic_from_local(100.0, -50.0, DEFAULT_ORIGIN)
    assert (gpi.lat, gpi.lon, gpi.hdg, gpi.time_boot_ms) == (round(lat * 1e7), round(lon * 1e7),
                                                             0, 1250)
    assert (gpi.vx, gpi.vy) == (150, 0)  # north 1.5 m/s, east 0
    ned = msgs["LOCAL_POSITION_NED"]
    assert (ned.x, ned.y, ned.vx) == pytest.approx((-50.0, 100.0, 1.5))
    assert msgs["ATTITUDE"].yaw == pytest.approx(0.0)
    assert msgs["ATTITUDE"].yawspeed == pytest.approx(-0.1)  # CCW turn is negative in NED
    assert msgs["NAMED_VALUE_FLOATgamma"].value == 3.5
    assert msgs["NAMED_VALUE_FLOATpath_err"].value == 0.75
    assert "SYS_STATUS" in msgs


def test_system_status_follows_health():
    system = System(1, "vehicle", 1, mav.MAV_TYPE_SUBMARINE)
    track = Track()
    assert system_status(system, track, 0.0, False) == mav.MAV_STATE_BOOT
    update(track, VehicleState(id=1, tick=0, t=0.0, pose=[0, 0, 0], vel=[0, 0]), now=10.0)
    assert system_status(system, track, 10.5, False) == mav.MAV_STATE_ACTIVE
    assert system_status(system, track, 10.5, True) == mav.MAV_STATE_STANDBY
    assert system_status(system, track, 13.0, False) == mav.MAV_STATE_CRITICAL  # stale pose
    track.qp_status = "PRIMAL_INFEASIBLE"
    assert system_status(system, track, 10.5, False) == mav.MAV_STATE_CRITICAL
    track.agent_alive = False
    assert system_status(system, track, 10.5, False) == mav.MAV_STATE_EMERGENCY


def test_pause_continue_and_other_commands():
    assert command_result(mav.MAV_CMD_DO_PAUSE_CONTINUE, 0) == (mav.MAV_RESULT_ACCEPTED, "pause")
    assert command_result(mav.MAV_CMD_DO_PAUSE_CONTINUE, 1) == (mav.MAV_RESULT_ACCEPTED, "resume")
    assert command_result(mav.MAV_CMD_DO_PAUSE_CONTINUE, 7)[1] is None
    assert command_result(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == (mav.MAV_RESULT_UNSUPPORTED,
                                                                   None)


def test_parameters_are_the_ids_and_the_controllers_numbers_within_16_characters():
    from shoal.mavlink.params import parameters

    scenario = {"controller": {"name": "safety_filter", "v_d": 1.5, "alpha": [1, 2],
                               "a_rather_long_key": 3.0, "mode": "text", "on": True},
                "vehicles": [{"id": 4, "params": {"v_d": 0.5}}], "targets": [{"id": 1}]}
    vehicle, target = systems_from_scenario(scenario)
    assert parameters(vehicle, scenario) == [
        ("SYSID_THISMAV", 4.0), ("SHOAL_ID", 4.0), ("SAFETYFI_ALPHA_1", 1.0),
        ("SAFETYFI_ALPHA_2", 2.0), ("SAFETYFI_ON", 1.0), ("SAFETYFI_V_D", 0.5)]
    assert parameters(target, scenario) == [("SYSID_THISMAV", 101.0), ("SHOAL_ID", 1.0)]
