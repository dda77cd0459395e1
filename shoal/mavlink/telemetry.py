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
from shoal.mavlink.geo import (
    Origin,
    geodetic_from_local,
    heading_cdeg,
    ned_from_local,
    velocity_en,
    wrap_pi,
    yaw_ned,
)
from shoal.mavlink.systems import System

mav = mavutil.mavlink

STALE_VEHICLE_S = 2.0  # wall s without a state: the vehicle is reported CRITICAL
STALE_TARGET_S = 5.0  # targets report at <= 1 Hz
BAD_QP = ("infeasible", "fail", "error", "max_iter", "nan")
NAME_GAMMA = "gamma"
NAME_PATH_ERROR = "path_err"  # NAMED_VALUE_FLOAT names are at most 10 characters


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
            track.yaw_rate = -wrap_pi(msg.pose[2] - track.pose[2]) / (msg.t - track.t)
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


def telemetry(system: System, track: Track, origin: Origin,
              errors: int = 0) -> list[mav.MAVLink_message]:
    """GLOBAL_POSITION_INT, LOCAL_POSITION_NED, ATTITUDE, SYS_STATUS and NAMED_VALUE_FLOATs
    of one system; empty before its first pose."""
    if track.pose is None:
        return []
    x, y, psi = track.pose
    ms = int(track.t * 1000.0) & 0xFFFFFFFF
    if system.kind == "vehicle" and track.vel is not None:
        ve, vn = velocity_en(system.model, psi, track.vel)
        yaw_rate = -track.vel[1] if system.model == "unicycle" else 0.0
    else:
        ve, vn = track.vel if track.vel is not None else (0.0, 0.0)
        yaw_rate = track.yaw_rate
    lat, lon = geodetic_from_local(x, y, origin)
    north, east = ned_from_local(x, y)
    alt_mm = int(round(origin.alt * 1000.0))
    out: list[mav.MAVLink_message] = [
        mav.MAVLink_global_position_int_message(
            ms, int(round(lat * 1e7)), int(round(lon * 1e7)), alt_mm, 0,
            _clamp16(vn * 100.0), _clamp16(ve * 100.0), 0, heading_cdeg(psi)),
        mav.MAVLink_local_position_ned_message(ms, north, east, 0.0, vn, ve, 0.0),
        mav.MAVLink_attitude_message(ms, 0.0, 0.0, yaw_ned(psi), 0.0, 0.0, yaw_rate),
        mav.MAVLink_sys_status_message(0, 0, 0, 0, 65535, -1, -1, 0, min(errors, 65535),
                                       0, 0, 0, 0),
    ]
    if track.gamma is not None:
        out.append(mav.MAVLink_named_value_float_message(ms, NAME_GAMMA.encode(), track.gamma))
    if track.path_error is not None:
        out.append(mav.MAVLink_named_value_float_message(ms, NAME_PATH_ERROR.encode(),
                                                         track.path_error))
    return out
