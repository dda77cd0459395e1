"""Ground-station commands -> (COMMAND_ACK result, fleet action). Pure.

MAV_CMD_DO_PAUSE_CONTINUE pauses (param1 = 0) or continues (param1 = 1) the whole fleet;
MAV_CMD_REQUEST_MESSAGE of HOME_POSITION or AUTOPILOT_VERSION, MAV_CMD_GET_HOME_POSITION and
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES are accepted and the message is sent after the ACK
(`requested_message`); any other command is acknowledged MAV_RESULT_UNSUPPORTED.
"""

from __future__ import annotations

from pymavlink import mavutil

mav = mavutil.mavlink


REQUESTABLE = (mav.MAVLINK_MSG_ID_HOME_POSITION, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION)


def requested_message(command: int, param1: float) -> int | None:
    """The id of the message a command asks the system to send, if the bridge sends it."""
    if command == mav.MAV_CMD_REQUEST_MESSAGE and param1 in REQUESTABLE:
        return int(param1)
    if command == mav.MAV_CMD_GET_HOME_POSITION:
        return mav.MAVLINK_MSG_ID_HOME_POSITION
    if command == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES and param1 == 1:
        return mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION
    return None


def command_result(command: int, param1: float) -> tuple[int, str | None]:
    """(MAV_RESULT, FleetControl action or None) for one COMMAND_LONG / COMMAND_INT."""
    if requested_message(command, param1) is not None:
        return mav.MAV_RESULT_ACCEPTED, None
    if command == mav.MAV_CMD_DO_PAUSE_CONTINUE:
        if param1 == 0:
            return mav.MAV_RESULT_ACCEPTED, "pause"
        if param1 == 1:
            return mav.MAV_RESULT_ACCEPTED, "resume"
        return mav.MAV_RESULT_DENIED, None
    return mav.MAV_RESULT_UNSUPPORTED, None


def command_ack(command: int, result: int, target_system: int,
                target_component: int) -> mav.MAVLink_message:
    return mav.MAVLink_command_ack_message(command, result, 0, 0, target_system,
                                           target_component)
