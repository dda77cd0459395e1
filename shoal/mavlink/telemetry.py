"""The latest fleet messages per system, its health, and the MAVLink messages built from them.

Pure: `Track` is updated with decoded fleet messages and read to build pymavlink message
objects; sending them is the bridge's job. Time fields (`time_boot_ms`) carry the sim time of
the sample in ms, so a ground-station log can be matched with the recording.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink import mavutil

from proto import Command, Diagnostics, Message, PathInfo, TargetState, VehicleState
from shoal.geometry.frames import wrap_angle
from shoal.mavlink.geo import (
    Origin,
    geodetic_from_local,
    heading_cdeg,
    ned_from_local,
    velocity_en,
    yaw_ned,
)
from shoal.mavlink.systems import System

mav = mavutil.mavlink

STALE_VEHICLE_S = 2.0  # wall s without a state: the vehicle is reported CRITICAL
STALE_TARGET_S = 5.0  # targets report at <= 1 Hz
BAD_QP = ("infeasible", "fail", "error", "max_iter", "nan")
NAME_GAMMA = "gamma"
NAME_PATH_ERROR = "path_err"  # NAMED_VALUE_FLOAT names are at most 10 characters
UNKNOWN_U16 = 65535  # MAVLink's "unknown" for uint16 fields (eph, epv, cog)
MOVING_MS = 0.05  # m/s: below this a course over ground is not meaningful (reported unknown)


@dataclass
class Track:
    """What the bridge knows about one system."""

    pose: list[float] | None = None
    vel: list[float] | None = None
    t: float = 0.0  # sim time of the latest pose
    wall: float = -math.inf  # monotonic wall time the latest pose arrived
    yaw_rate: float = 0.0  # rad/s, NED sign (targets: from successive poses)
    gamma: float | None = None
    path_error: float | None = None
    qp_status: str = ""
    fallback: bool = False
    agent_alive: bool | None = None  # None: no liveliness seen for this vehicle


def update(track: Track, msg: Message, now: float) -> None:
    """Fold one decoded fleet message into `track` (now: monotonic wall time)."""
    if isinstance(msg, VehicleState):
        track.pose, track.vel, track.t, track.wall = list(msg.pose), list(msg.vel), msg.t, now
    elif isinstance(msg, TargetState):
        if track.pose is not None and msg.t > track.t:
            track.yaw_rate = -wrap_angle(msg.pose[2] - track.pose[2]) / (msg.t - track.t)
            dt = msg.t - track.t
            track.vel = [(msg.pose[0] - track.pose[0]) / dt, (msg.pose[1] - track.pose[1]) / dt]
        track.pose, track.t, track.wall = list(msg.pose), msg.t, now
    elif isinstance(msg, Diagnostics):
        track.qp_status = msg.qp_status
        if "path_error" in msg.values:
            track.path_error = msg.values["path_error"]
        if "gamma" in msg.values:
            track.gamma = msg.values["gamma"]
    elif isinstance(msg, PathInfo):
        track.gamma = msg.gamma
    elif isinstance(msg, Command):
        track.fallback = msg.fallback
        if msg.diag is not None:
            update(track, msg.diag, now)
        if msg.path is not None:
            update(track, msg.path, now)


def system_status(system: System, track: Track, now: float, paused: bool) -> int:
    """HEARTBEAT.system_status from the vehicle's health.

    BOOT before the first pose; STANDBY while the fleet is paused; EMERGENCY when the
    vehicle's agent process is gone; CRITICAL when its pose is stale, its QP fails or the
    world is applying a failsafe command; ACTIVE otherwise."""
    if track.pose is None:
        return mav.MAV_STATE_BOOT
    if paused:
        return mav.MAV_STATE_STANDBY
    if track.agent_alive is False:
        return mav.MAV_STATE_EMERGENCY
    stale = STALE_TARGET_S if system.kind == "target" else STALE_VEHICLE_S
    qp_bad = any(word in track.qp_status.lower() for word in BAD_QP)
    if now - track.wall > stale or qp_bad or track.fallback:
        return mav.MAV_STATE_CRITICAL
    return mav.MAV_STATE_ACTIVE


def heartbeat(system: System, status: int) -> mav.MAVLink_message:
    base = mav.MAV_MODE_FLAG_AUTO_ENABLED
    if status in (mav.MAV_STATE_ACTIVE, mav.MAV_STATE_CRITICAL):
        base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
    return mav.MAVLink_heartbeat_message(system.mav_type, mav.MAV_AUTOPILOT_GENERIC, base, 0,
                                         status, 3)


def _clamp16(v: float) -> int:
    return max(-32768, min(32767, int(round(v))))


def _motion(system: System, track: Track) -> tuple[float, float, float]:
    """(east, north) ground velocity in m/s and the NED yaw rate in rad/s of a posed track."""
    psi = track.pose[2]
    if system.kind == "vehicle" and track.vel is not None:
        ve, vn = velocity_en(system.model, psi, track.vel)
        return ve, vn, (-track.vel[1] if system.model == "unicycle" else 0.0)
    ve, vn = track.vel if track.vel is not None else (0.0, 0.0)
    return ve, vn, track.yaw_rate


def _course_cdeg(ve: float, vn: float) -> int:
    """Course over ground in centidegrees from North, UINT16_MAX when not moving."""
    if math.hypot(ve, vn) < MOVING_MS:
        return UNKNOWN_U16
    return int(round(math.degrees(math.atan2(ve, vn)) * 100.0)) % 36000


def telemetry(system: System, track: Track, origin: Origin,
              errors: int = 0) -> list[mav.MAVLink_message]:
    """GLOBAL_POSITION_INT, LOCAL_POSITION_NED, ATTITUDE, GPS_RAW_INT, VFR_HUD, SYS_STATUS and
    NAMED_VALUE_FLOATs of one system; empty before its first pose.

    GPS_RAW_INT reports the simulated position as a 3D fix with unknown accuracy and satellite
    count (UINT16_MAX, 255): the world's measurement noise is in the position already, not
    modelled as a receiver. VFR_HUD gives the ground speed as both speeds (there is no water or
    air current in the world's velocity) and no throttle (0)."""
    if track.pose is None:
        return []
    x, y, psi = track.pose
    ms = int(track.t * 1000.0) & 0xFFFFFFFF
    ve, vn, yaw_rate = _motion(system, track)
    speed = math.hypot(ve, vn)
    lat, lon = geodetic_from_local(x, y, origin)
    lat_e7, lon_e7 = int(round(lat * 1e7)), int(round(lon * 1e7))
    north, east = ned_from_local(x, y)
    alt_mm = int(round(origin.alt * 1000.0))
    out: list[mav.MAVLink_message] = [
        mav.MAVLink_global_position_int_message(
            ms, lat_e7, lon_e7, alt_mm, 0,
            _clamp16(vn * 100.0), _clamp16(ve * 100.0), 0, heading_cdeg(psi)),
        mav.MAVLink_local_position_ned_message(ms, north, east, 0.0, vn, ve, 0.0),
        mav.MAVLink_attitude_message(ms, 0.0, 0.0, yaw_ned(psi), 0.0, 0.0, yaw_rate),
        mav.MAVLink_gps_raw_int_message(
            int(track.t * 1e6), mav.GPS_FIX_TYPE_3D_FIX, lat_e7, lon_e7, alt_mm, UNKNOWN_U16,
            UNKNOWN_U16, min(int(round(speed * 100.0)), UNKNOWN_U16 - 1),
            _course_cdeg(ve, vn), 255),
        mav.MAVLink_vfr_hud_message(speed, speed, heading_cdeg(psi) // 100, 0, origin.alt,
                                    0.0),
        mav.MAVLink_sys_status_message(0, 0, 0, 0, 65535, -1, -1, 0, min(errors, 65535),
                                       0, 0, 0, 0),
    ]
    if track.gamma is not None:
        out.append(mav.MAVLink_named_value_float_message(ms, NAME_GAMMA.encode(), track.gamma))
    if track.path_error is not None:
        out.append(mav.MAVLink_named_value_float_message(ms, NAME_PATH_ERROR.encode(),
                                                         track.path_error))
    return out


def home_position(system: System, origin: Origin) -> mav.MAVLink_message | None:
    """HOME_POSITION: the system's start in the scenario (None without one)."""
    if system.home is None:
        return None
    x, y = system.home
    lat, lon = geodetic_from_local(x, y, origin)
    north, east = ned_from_local(x, y)
    return mav.MAVLink_home_position_message(
        int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(origin.alt * 1000.0)),
        north, east, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0)


def ais_vessel(system: System, track: Track, origin: Origin,
               now: float) -> mav.MAVLink_message | None:
    """AIS_VESSEL of a target shown as traffic (None before its first report): MMSI is the
    target's MAVLink system id, name TARGET <id>, under way; course, speed and turn rate from
    successive reports; tslc: wall s since its latest report; no dimensions or call sign."""
    if track.pose is None:
        return None
    x, y, psi = track.pose
    ve, vn, yaw_rate = _motion(system, track)
    lat, lon = geodetic_from_local(x, y, origin)
    cog = _course_cdeg(ve, vn)
    flags = mav.AIS_FLAGS_VALID_VELOCITY | mav.AIS_FLAGS_VALID_TURN_RATE | mav.AIS_FLAGS_VALID_NAME
    if cog != UNKNOWN_U16:
        flags |= mav.AIS_FLAGS_VALID_COG
    turn = max(-127, min(127, int(round(math.degrees(yaw_rate) * 10.0))))  # ddeg/s
    return mav.MAVLink_ais_vessel_message(
        system.sysid, int(round(lat * 1e7)), int(round(lon * 1e7)),
        0 if cog == UNKNOWN_U16 else cog, heading_cdeg(psi),
        min(int(round(math.hypot(ve, vn) * 100.0)), UNKNOWN_U16 - 1), turn,
        mav.AIS_NAV_STATUS_UNDER_WAY, 0, 0, 0, 0, 0, b"", f"TARGET {system.ident}".encode(),
        min(int(max(now - track.wall, 0.0)), UNKNOWN_U16), flags)


# what the bridge implements (docs/operations.md): MISSION_INT and MISSION (float) items,
# COMMAND_INT, REAL32 parameters, MAVLink 2; no FTP
CAPABILITIES = (mav.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2)


def autopilot_version(version: str) -> mav.MAVLink_message:
    """AUTOPILOT_VERSION: CAPABILITIES, and Shoal's version as the flight software version
    (major << 24 | minor << 16 | patch << 8 | FIRMWARE_VERSION_TYPE_DEV); ids unknown (0)."""
    parts = [int(p) if p.isdigit() else 0 for p in (version.split(".") + ["0", "0"])[:3]]
    sw = (parts[0] & 0xFF) << 24 | (parts[1] & 0xFF) << 16 | (parts[2] & 0xFF) << 8 \
        | mav.FIRMWARE_VERSION_TYPE_DEV
    return mav.MAVLink_autopilot_version_message(CAPABILITIES, sw, 0, 0, 0, [0] * 8, [0] * 8,
                                                 [0] * 8, 0, 0, 0)
