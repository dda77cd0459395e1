"""Shoal's wire protocol: the key space and every message of the fleet as a typed msgpack record."""

from proto.keys import Keys, key_class
from proto.messages import (
    SCHEMA_VERSION,
    Clock,
    Command,
    DecodeError,
    Diagnostics,
    Event,
    FleetControl,
    Message,
    Obstacles,
    PathInfo,
    Priorities,
    TargetState,
    TickRecord,
    VehicleState,
    decode,
    encode,
)

__all__ = [
    "SCHEMA_VERSION", "Clock", "Command", "DecodeError", "Diagnostics", "Event", "FleetControl",
    "Keys", "Message", "Obstacles", "PathInfo", "Priorities", "TargetState", "TickRecord",
    "VehicleState",
    "decode", "encode", "key_class",
]
