"""Typed fleet messages with msgpack encode/decode and validation.

Every message is a msgpack map ``{"v": SCHEMA_VERSION, "k": <kind>, ...fields}``. `decode`
checks the version, the kind, every field's type, that numbers are finite, id ranges and array
sizes; any failure raises `DecodeError`, the one exception callers count and drop.

The records are msgspec Structs whose field types carry the checks (`Meta` bounds: a float
bounded by +-DBL_MAX rejects NaN and infinities), so a payload is decoded and validated in one
C call (about 1 us instead of 20-60 us of Python checks); the bytes on the wire are the same
msgpack maps as before.
"""

from __future__ import annotations

import sys
from typing import Annotated, Any, ClassVar, Literal, Union

import msgspec

SCHEMA_VERSION = 1
MAX_ID = 65535
MAX_ARRAY = 4096
MAX_STR = 4096
_DBL_MAX = sys.float_info.max


class DecodeError(ValueError):
    """A payload that is not a valid message of the expected kind."""


def _int(lo: int = 0, hi: int = MAX_ID) -> Any:
    return Annotated[int, msgspec.Meta(ge=lo, le=hi)]


def _float(lo: float = -_DBL_MAX, hi: float = _DBL_MAX) -> Any:
    return Annotated[float, msgspec.Meta(ge=lo, le=hi)]  # NaN fails both bounds


Finite = _float()
Tick = _int(0, 2**53)
Id = _int(1)
Str = Annotated[str, msgspec.Meta(max_length=MAX_STR)]
Key = Annotated[str, msgspec.Meta(max_length=64)]
Ints = Annotated[list[_int()], msgspec.Meta(max_length=MAX_ARRAY)]
FMap = Annotated[dict[Key, Finite], msgspec.Meta(max_length=MAX_ARRAY)]
IMap = Annotated[dict[Key, _int(-(2**31), 2**31)], msgspec.Meta(max_length=MAX_ARRAY)]
Mat = Annotated[list[Annotated[list[Finite], msgspec.Meta(max_length=MAX_ARRAY)]],
                msgspec.Meta(max_length=MAX_ARRAY)]


def _vec(n: int) -> Any:
    return Annotated[list[Finite], msgspec.Meta(min_length=n, max_length=n)]


NonNegative = _float(0.0)
MaybeId = _int()  # 0 = none
Vec2, Vec3 = _vec(2), _vec(3)


class Message(msgspec.Struct, tag_field="k", forbid_unknown_fields=True, kw_only=True):
    """Base of every record. Subclasses name their kind as the Struct tag."""

    KIND: ClassVar[str] = ""
    v: Literal[1] = SCHEMA_VERSION  # type: ignore[valid-type]

    def to_dict(self) -> dict[str, Any]:
        """The fields (shallow: numbers, strings, flat lists and maps), without v and k."""
        return {n: getattr(self, n) for n in self.__struct_fields__ if n != "v"}


class VehicleState(Message, tag="state"):
    """Measured state of one vehicle at `tick` (noise per the scenario), inside the tick's
    Clock. pose = [x, y, psi] (east, north, heading from east, rad); vel = [v_f, omega] for a
    unicycle, [vx, vy] for an integrator."""

    id: Id
    tick: Tick
    t: NonNegative
    pose: Vec3
    vel: Vec2


class TargetState(Message, tag="target"):
    """A target's report: position and heading (broadcast at most 1 Hz over the lossy link)."""

    id: Id
    t: NonNegative
    pose: Vec3
    seq: Tick = 0


class Obstacles(Message, tag="obstacles"):
    """Detections of one observer: per obstacle its id and the four corners of its bounding box
    (rows [x, y])."""

    t: NonNegative
    ids: Ints = []
    corners: Mat = []  # 4 rows per obstacle, in the order of `ids`
    observer: MaybeId = 0


class Clock(Message, tag="clock"):
    """The world's tick: sim time, and everything the world measured for this tick, in one
    message (one put per tick instead of one per vehicle): every vehicle's measured state, the
    target reports due this tick, each vehicle's obstacle detections. In lockstep, agents answer
    tick `tick` with a Command tagged `tick`. A paused or final Clock carries no measurements."""

    tick: Tick
    t: NonNegative
    dt: NonNegative
    paused: bool = False
    final: bool = False
    states: Annotated[list[VehicleState], msgspec.Meta(max_length=MAX_ARRAY)] = []
    targets: Annotated[list[TargetState], msgspec.Meta(max_length=MAX_ARRAY)] = []
    detections: Annotated[list[Obstacles], msgspec.Meta(max_length=MAX_ARRAY)] = []


class Diagnostics(Message, tag="diag"):
    """Per-step diagnostics of an agent, inside its Command. `values` holds named scalars
    (path_error, gamma, ...); `active`/`active_gamma` the ids of its active barrier rows (the
    supervisor's consistency graph, 4.35)."""

    id: Id
    tick: Tick
    t: NonNegative
    values: FMap = {}
    qp_status: Str = ""
    qp_solve_us: NonNegative = 0.0
    active: Ints = []
    active_gamma: Ints = []


class PathInfo(Message, tag="path"):
    """What a vehicle tells neighbours: path variable, its rate, pose, control (Assumption 5)."""

    id: Id
    t: NonNegative
    gamma: Finite
    gamma_dot: Finite
    pose: Vec3
    u: Vec2
    seq: Tick = 0
    extra: FMap = {}


class Command(Message, tag="cmd"):
    """Control command of vehicle `id` for tick `tick`: u = [v_f, omega] or [ux, uy], with the
    step's diagnostics and, on a tick the vehicle also published its PathInfo, a copy of it
    (one put per agent and tick; the world reads u and forwards the Command in its
    TickRecord, from which the supervisor reads the diagnostics and the recorder all three)."""

    id: Id
    tick: Tick
    u: Vec2
    fallback: bool = False
    diag: Diagnostics | None = None
    path: PathInfo | None = None


class TickRecord(Message, tag="record"):
    """What the world sent and received in one tick, for the processes that watch the whole
    fleet (recorder, supervisor): its Clock and every Command it received since the last
    record (late ones too), each as the original (key, payload) pair. One put per tick
    instead of one per vehicle to each watcher (docs/performance.md)."""

    tick: Tick
    t: NonNegative
    keys: Annotated[list[Str], msgspec.Meta(max_length=MAX_ARRAY)] = []
    payloads: Annotated[list[bytes], msgspec.Meta(max_length=MAX_ARRAY)] = []


class Priorities(Message, tag="priorities"):
    """Priority of each vehicle: `priorities[str(id)] = p` (larger is higher)."""

    t: NonNegative
    priorities: IMap = {}
    seq: Tick = 0


class FleetControl(Message, tag="control"):
    """A request to the world: 'pause', 'resume' or 'stop'."""

    action: Str
    source: Str = ""


class Event(Message, tag="event"):
    """A log line for people (fault, infeasible QP, priority change, link outage)."""

    t: NonNegative
    level: Str = "info"
    source: Str = ""
    text: Str = ""


_KINDS: tuple[type[Message], ...] = (Clock, VehicleState, Command, PathInfo, Diagnostics,
                                      TargetState, Obstacles, Priorities, FleetControl, Event,
                                      TickRecord)
_REGISTRY: dict[str, type[Message]] = {}
for _cls in _KINDS:
    _cls.KIND = _cls.__struct_config__.tag
    _REGISTRY[_cls.KIND] = _cls
_ANY = msgspec.msgpack.Decoder(Union[_KINDS])  # noqa: UP007 (a runtime union of the kinds)
_TYPED = {cls: msgspec.msgpack.Decoder(cls) for cls in _KINDS}
_ENCODER = msgspec.msgpack.Encoder()


def encode(msg: Message) -> bytes:
    """msgpack bytes of `msg` with its schema version and kind."""
    return _ENCODER.encode(msg)


def decode(payload: bytes, expected: type[Message] | None = None) -> Message:
    """Decode and validate `payload`; raises DecodeError on anything but a valid message."""
    if len(payload) > 1 << 20:
        raise DecodeError("payload larger than 1 MiB")
    try:
        msg = (_ANY if expected is None else _TYPED[expected]).decode(payload)
    except msgspec.ValidationError as exc:
        raise DecodeError(_explain(payload, expected, exc)) from None
    except msgspec.DecodeError as exc:
        raise DecodeError(f"not msgpack: {exc}") from None
    for det in (msg,) if isinstance(msg, Obstacles) else \
            msg.detections if isinstance(msg, Clock) else ():
        if len(det.corners) != 4 * len(det.ids):
            raise DecodeError("obstacles: need 4 corner rows per id")
        if any(len(r) != 2 for r in det.corners):
            raise DecodeError("obstacles: corner rows are [x, y]")
    return msg


def _explain(payload: bytes, expected: type[Message] | None,
             exc: msgspec.ValidationError) -> str:
    """The reason of a rejected payload, naming the version or kind where those are wrong."""
    try:
        raw = msgspec.msgpack.decode(payload)
    except msgspec.DecodeError:
        return str(exc)
    if not isinstance(raw, dict):
        return "not a map"
    if raw.get("v") != SCHEMA_VERSION:
        return f"schema version {raw.get('v')!r}, expected {SCHEMA_VERSION}"
    kind = raw.get("k")
    if not isinstance(kind, str) or kind not in _REGISTRY:
        return f"unknown kind {kind!r}"
    if expected is not None and kind != expected.KIND:
        return f"kind {kind!r}, expected {expected.KIND!r}"
    return str(exc)
