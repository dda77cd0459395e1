"""Ground-station commands -> (COMMAND_ACK result, fleet action). Pure.

MAV_CMD_DO_PAUSE_CONTINUE pauses (param1 = 0) or continues (param1 = 1) the whole fleet; any
other command is acknowledged MAV_RESULT_UNSUPPORTED.
"""

from __future__ import annotations

from pymavlink import mavutil

mav = mavutil.mavlink


def command_result(command: int, param1: float) -> tuple[int, str | None]:
    """(MAV_RESULT, FleetControl action or None) for one COMMAND_LONG / COMMAND_INT."""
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
