"""MAVLink FTP (FILE_TRANSFER_PROTOCOL) refused at once. Pure.

The bridge serves no files. A ground station tries FTP first for parameters and missions
(MAVProxy: `@PARAM/param.pck`) and, unanswered, retries until its own timeout before falling
back to the message protocols; a NAK makes it fall back at once. Replies follow the protocol's
header (seq + 1, the request's session and opcode as req_opcode): TerminateSession and
ResetSessions are ACKed (nothing is open), opening, listing or checksumming a path is NAKed
FileNotFound, anything else UnknownCommand.
"""

from __future__ import annotations

import struct
from typing import Any

from pymavlink import mavutil

mav = mavutil.mavlink

HEADER = struct.Struct("<HBBBBBBI")  # seq, session, opcode, size, req_opcode, burst, pad, offset
PAYLOAD_LEN = 251
OP_TERMINATE_SESSION, OP_RESET_SESSIONS = 1, 2
OP_ACK, OP_NAK = 128, 129
PATH_OPS = {3, 4, 14, 16}  # ListDirectory, OpenFileRO, CalcFileCRC32, ListDirectoryWithTime
ERR_UNKNOWN_COMMAND, ERR_FILE_NOT_FOUND = 7, 10


def ftp_reply(msg: Any) -> mav.MAVLink_message | None:
    """The ACK or NAK of one FILE_TRANSFER_PROTOCOL request, None for a malformed one."""
    raw = bytes(bytearray(msg.payload))
    if len(raw) < HEADER.size:
        return None
    seq, session, opcode, _, _, _, _, _ = HEADER.unpack_from(raw)
    if opcode in (OP_ACK, OP_NAK):
        return None  # a reply, not a request
    if opcode in (OP_TERMINATE_SESSION, OP_RESET_SESSIONS):
        reply, body = OP_ACK, b""
    else:
        reply = OP_NAK
        body = bytes([ERR_FILE_NOT_FOUND if opcode in PATH_OPS else ERR_UNKNOWN_COMMAND])
    out = HEADER.pack((seq + 1) % 65536, session, reply, len(body), opcode, 0, 0, 0) + body
    return mav.MAVLink_file_transfer_protocol_message(
        0, msg.get_srcSystem(), msg.get_srcComponent(), list(out.ljust(PAYLOAD_LEN, b"\0")))
