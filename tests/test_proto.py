"""Every fleet message round-trips; anything else is one DecodeError."""

import math

import msgpack
import pytest

from proto import (
    SCHEMA_VERSION,
    Clock,
    Command,
    DecodeError,
    Diagnostics,
    Event,
    FleetControl,
    Obstacles,
    PathInfo,
    Priorities,
    TargetState,
    VehicleState,
    decode,
    encode,
)
from proto.keys import Keys, key_class, vehicle_id_of

MESSAGES = [
    Clock(tick=3, t=0.3, dt=0.1),
    Clock(tick=3, t=0.3, dt=0.1, states=[VehicleState(id=1, tick=3, t=0.3, pose=[1.0, 2.0, 0.5],
                                                      vel=[1.0, 0.1])],
          targets=[TargetState(id=4, t=0.3, pose=[6.0, 0.0, 1.0], seq=3)],
          detections=[Obstacles(t=0.3, ids=[7], corners=[[0, 0], [1, 0], [1, 1], [0, 1]],
                                observer=1)]),
    VehicleState(id=1, tick=3, t=0.3, pose=[1.0, 2.0, 0.5], vel=[1.0, 0.1]),
    Command(id=2, tick=3, u=[0.5, -0.2]),
    Command(id=2, tick=3, u=[0.5, -0.2], diag=Diagnostics(id=2, tick=3, t=0.3,
                                                          values={"mu": 0.5})),
    PathInfo(id=3, t=1.0, gamma=4.0, gamma_dot=1.0, pose=[0.0, 0.0, 0.0], u=[1.0, 0.0],
             seq=1, extra={"xd": 1.0}),
    Diagnostics(id=1, tick=3, t=0.3, values={"path_error": 0.1}, qp_status="solved",
                qp_solve_us=20.0, active=[2], active_gamma=[3]),
    TargetState(id=1, t=1.0, pose=[60.0, 0.0, -1.57], seq=10),
    Obstacles(t=1.0, ids=[7], corners=[[0, 0], [1, 0], [1, 1], [0, 1]], observer=1),
    Priorities(t=1.0, priorities={"1": 2, "2": 3}, seq=1),
    FleetControl(action="pause", source="gcs"),
    Event(t=1.0, level="warning", source="world", text="failsafe"),
]


@pytest.mark.parametrize("msg", MESSAGES, ids=lambda m: m.KIND)
def test_round_trip(msg):
    assert decode(encode(msg), type(msg)) == msg


def _raw(**fields):
    return msgpack.packb({"v": SCHEMA_VERSION, "k": "state", "id": 1, "tick": 0, "t": 0.0,
                          "pose": [0.0, 0.0, 0.0], "vel": [0.0, 0.0], **fields})


@pytest.mark.parametrize("payload", [
    b"", b"\xc1\xff garbage", msgpack.packb([1, 2, 3]), msgpack.packb("state"),
    _raw(v=0), _raw(k="nonsense"), _raw(id=0), _raw(id=70000), _raw(id="1"), _raw(id=True),
    _raw(t=float("nan")), _raw(t=-1.0), _raw(pose=[0.0, math.inf, 0.0]), _raw(pose=[0.0, 0.0]),
    _raw(vel=[0.0] * 100000), _raw(pose="xyz"), _raw(extra_field=1),
    msgpack.packb({"v": SCHEMA_VERSION, "k": "state", "id": 1}),
    b"\x00" * (2 << 20),
], ids=lambda p: repr(p[:12]))
def test_malformed_payloads_raise_one_error_type(payload):
    with pytest.raises(DecodeError):
        decode(payload, VehicleState)


def test_kind_must_match_what_the_key_carries():
    with pytest.raises(DecodeError, match="expected 'cmd'"):
        decode(encode(MESSAGES[1]), Command)


def test_a_bad_measurement_inside_the_clock_rejects_the_clock():
    bad = Clock(tick=1, t=0.1, dt=0.1, states=[VehicleState(id=1, tick=1, t=0.1,
                                                           pose=[0.0, 0.0, 0.0], vel=[0.0, 0.0])])
    raw = msgpack.unpackb(encode(bad))
    raw["states"][0]["pose"] = [0.0, float("nan"), 0.0]
    with pytest.raises(DecodeError):
        decode(msgpack.packb(raw), Clock)
    raw["states"][0]["pose"] = [0.0, 0.0, 0.0]
    raw["detections"] = [{"v": 1, "k": "obstacles", "t": 0.1, "ids": [1], "corners": [[0, 0]]}]
    with pytest.raises(DecodeError, match="4 corner rows"):
        decode(msgpack.packb(raw), Clock)


def test_obstacle_corners_must_come_in_fours():
    bad = msgpack.packb({"v": SCHEMA_VERSION, "k": "obstacles", "t": 0.0, "ids": [1, 2],
                         "corners": [[0, 0], [1, 0], [1, 1], [0, 1]]})
    with pytest.raises(DecodeError, match="4 corner rows"):
        decode(bad)


def test_key_space_and_classes():
    k = Keys("r1")
    assert k.cmd(3) == "shoal/r1/vehicle/3/cmd"
    assert key_class(k.cmd(2)) == "cmd"
    assert key_class(k.priorities) == "priorities"
    assert key_class(k.clock) == "clock"
    assert vehicle_id_of(k.path(12)) == 12
    assert key_class("shoal/r1/unheard/of") == "other"
