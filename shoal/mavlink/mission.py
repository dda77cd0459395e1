"""A vehicle's path as a MAVLink mission, for a ground station's plan view. Pure.

The mission protocol's download side: MISSION_REQUEST_LIST -> MISSION_COUNT, each
MISSION_REQUEST_INT (or the older MISSION_REQUEST) -> MISSION_ITEM_INT (MISSION_ITEM). The
items are MAV_CMD_NAV_WAYPOINTs in MAV_FRAME_GLOBAL_INT sampled along the vehicle's path
(`WAYPOINTS` points, one lap of a circle, geometry.scene.path_polyline), converted with the run's
origin (shoal.mavlink.geo); altitude is the origin's. Targets, vehicles without a path and the
fence and rally lists have no items (MISSION_COUNT 0). Uploads and clears are refused
(MISSION_ACK MAV_MISSION_DENIED): the fleet's paths come from the scenario.
"""

from __future__ import annotations

from typing import Any

from pymavlink import mavutil

from shoal.mavlink.geo import Origin, geodetic_from_local
from shoal.mavlink.systems import System

mav = mavutil.mavlink

WAYPOINTS = 24


def waypoints(system: System, scenario: dict[str, Any], origin: Origin,
              n: int = WAYPOINTS) -> list[tuple[float, float]]:
    """(lat, lon) in degrees of the mission of one system."""
    from shoal.geometry.scene import path_polyline

    if system.kind != "vehicle":
        return []
    for v in scenario.get("vehicles", []):
        if int(v.get("id", 0)) == system.ident:
            line = path_polyline(v.get("path", {}), n)
            if line is None:
                return []
            return [geodetic_from_local(float(x), float(y), origin) for x, y in line]
    return []


def _item(points: list[tuple[float, float]], seq: int, alt: float, dst: tuple[int, int],
          as_int: bool) -> mav.MAVLink_message:
    lat, lon = points[seq]
    current = 1 if seq == 0 else 0
    if as_int:
        return mav.MAVLink_mission_item_int_message(
            dst[0], dst[1], seq, mav.MAV_FRAME_GLOBAL_INT, mav.MAV_CMD_NAV_WAYPOINT, current, 1,
            0.0, 0.0, 0.0, float("nan"), int(round(lat * 1e7)), int(round(lon * 1e7)), alt,
            mav.MAV_MISSION_TYPE_MISSION)
    return mav.MAVLink_mission_item_message(
        dst[0], dst[1], seq, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_NAV_WAYPOINT, current, 1,
        0.0, 0.0, 0.0, float("nan"), lat, lon, alt, mav.MAV_MISSION_TYPE_MISSION)


def answer_mission(points: list[tuple[float, float]], alt: float,
                   msg: Any) -> list[mav.MAVLink_message]:
    """Replies to one mission-protocol request addressed to this system."""
    kind = msg.get_type()
    dst = (msg.get_srcSystem(), msg.get_srcComponent())
    mission_type = getattr(msg, "mission_type", mav.MAV_MISSION_TYPE_MISSION)
    items = points if mission_type == mav.MAV_MISSION_TYPE_MISSION else []
    if kind == "MISSION_REQUEST_LIST":
        return [mav.MAVLink_mission_count_message(dst[0], dst[1], len(items), mission_type)]
    if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
        if 0 <= msg.seq < len(items):
            return [_item(items, msg.seq, alt, dst, kind == "MISSION_REQUEST_INT")]
        return [mav.MAVLink_mission_ack_message(dst[0], dst[1],
                                                mav.MAV_MISSION_INVALID_SEQUENCE, mission_type)]
    if kind in ("MISSION_COUNT", "MISSION_CLEAR_ALL"):
        return [mav.MAVLink_mission_ack_message(dst[0], dst[1], mav.MAV_MISSION_DENIED,
                                                mission_type)]
    return []
