"""Typed fleet messages with msgpack encode/decode and validation.

Every message is a msgpack map ``{"v": SCHEMA_VERSION, "k": <kind>, ...fields}``. `decode`
checks the version, the kind, every field's type, that numbers are finite, id ranges and array
sizes; any failure raises `DecodeError`, the one exception callers count and drop.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, ClassVar

import msgpack

SCHEMA_VERSION = 1
MAX_ID = 65535
MAX_ARRAY = 4096
MAX_STR = 4096


class DecodeError(ValueError):
    """A payload that is not a valid message of the expected kind."""


@dataclass(frozen=True)
class Spec:
    kind: str  # int, float, bool, str, vec, ints, fmap, mat, any_list
    length: int | None = None  # fixed length for vec
    lo: float | None = None
    hi: float | None = None


def _f(kind: str, default: Any = MISSING, **kw: Any) -> Any:
    meta = {"spec": Spec(kind, **kw)}
    if default is MISSING:
        return field(metadata=meta)
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda d=default: type(d)(d), metadata=meta)
    return field(default=default, metadata=meta)


def _finite(name: str, x: Any) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise DecodeError(f"{name}: expected a number, got {type(x).__name__}")
    x = float(x)
    if not math.isfinite(x):
        raise DecodeError(f"{name}: not finite")
    return x


def _check(name: str, spec: Spec, x: Any) -> Any:
    k = spec.kind
    if k == "int":
        if isinstance(x, bool) or not isinstance(x, int):
            raise DecodeError(f"{name}: expected an integer, got {type(x).__name__}")
        lo = 0 if spec.lo is None else spec.lo
        hi = MAX_ID if spec.hi is None else spec.hi
        if not lo <= x <= hi:
            raise DecodeError(f"{name}: {x} out of range [{lo}, {hi}]")
        return x
    if k == "float":
        v = _finite(name, x)
        if spec.lo is not None and v < spec.lo or spec.hi is not None and v > spec.hi:
            raise DecodeError(f"{name}: {v} out of range")
        return v
    if k == "bool":
        if not isinstance(x, bool):
            raise DecodeError(f"{name}: expected a boolean")
        return x
    if k == "str":
        if not isinstance(x, str) or len(x) > MAX_STR:
            raise DecodeError(f"{name}: expected a string of at most {MAX_STR} characters")
        return x
    if k in ("vec", "ints", "mat", "fmap", "imap"):
        if k == "fmap" or k == "imap":
            if not isinstance(x, dict) or len(x) > MAX_ARRAY:
                raise DecodeError(f"{name}: expected a map of at most {MAX_ARRAY} entries")
            out = {}
            for key, val in x.items():
                if not isinstance(key, str) or len(key) > 64:
                    raise DecodeError(f"{name}: keys must be short strings")
                out[key] = (_check(f"{name}.{key}", Spec("int", lo=-(2**31), hi=2**31), val)
                            if k == "imap" else _finite(f"{name}.{key}", val))
            return out
        if not isinstance(x, (list, tuple)) or len(x) > MAX_ARRAY:
            raise DecodeError(f"{name}: expected an array of at most {MAX_ARRAY} items")
        if spec.length is not None and len(x) != spec.length:
            raise DecodeError(f"{name}: expected {spec.length} items, got {len(x)}")
        if k == "vec":
            return [_finite(f"{name}[{i}]", v) for i, v in enumerate(x)]
        if k == "ints":
            return [_check(f"{name}[{i}]", Spec("int"), v) for i, v in enumerate(x)]
        rows = [_check(f"{name}[{i}]", Spec("vec"), v) for i, v in enumerate(x)]
        return rows
    raise AssertionError(k)


@dataclass
class Message:
    """Base of every record. Subclasses set KIND and declare fields with `_f`."""

    KIND: ClassVar[str] = ""

    def to_dict(self) -> dict[str, Any]:
        # shallow: every field is a number, string, flat list or flat map (asdict deep-copies)
        names = _FIELD_NAMES.get(type(self))
        if names is None:
            names = _FIELD_NAMES[type(self)] = tuple(f.name for f in fields(self))
        return {n: getattr(self, n) for n in names}


_FIELD_NAMES: dict[type, tuple[str, ...]] = {}


_REGISTRY: dict[str, type[Message]] = {}


def _register(cls: type[Message]) -> type[Message]:
    _REGISTRY[cls.KIND] = cls
    return cls


@_register
@dataclass
class Clock(Message):
    """World clock. In lockstep, agents answer tick `tick` with a Command tagged `tick`."""

    KIND: ClassVar[str] = "clock"
    tick: int = _f("int", hi=2**53)
    t: float = _f("float", lo=0.0)
    dt: float = _f("float", lo=0.0)
    paused: bool = _f("bool", False)
    final: bool = _f("bool", False)


@_register
@dataclass
class VehicleState(Message):
    """Measured state of one vehicle at `tick` (noise per the scenario).

    pose = [x, y, psi] (east, north, heading from east, rad); vel = [v_f, omega] for a unicycle,
    [vx, vy] for an integrator. `pre` counts the messages of this tick the world published for
    this vehicle before this one (target reports, its detections): the agent waits for them."""

    KIND: ClassVar[str] = "state"
    id: int = _f("int", lo=1)
    tick: int = _f("int", hi=2**53)
    t: float = _f("float", lo=0.0)
    pose: list = _f("vec", length=3)
    vel: list = _f("vec", length=2)
    pre: int = _f("int", 0, hi=MAX_ARRAY)


@_register
@dataclass
class Command(Message):
    """Control command of vehicle `id` for tick `tick`: u = [v_f, omega] or [ux, uy]."""

    KIND: ClassVar[str] = "cmd"
    id: int = _f("int", lo=1)
    tick: int = _f("int", hi=2**53)
    u: list = _f("vec", length=2)
    fallback: bool = _f("bool", False)


@_register
@dataclass
class PathInfo(Message):
    """What a vehicle tells neighbours: path variable, its rate, pose, control (Assumption 5)."""

    KIND: ClassVar[str] = "path"
    id: int = _f("int", lo=1)
    t: float = _f("float", lo=0.0)
    gamma: float = _f("float")
    gamma_dot: float = _f("float")
    pose: list = _f("vec", length=3)
    u: list = _f("vec", length=2)
    seq: int = _f("int", 0, hi=2**53)
    extra: dict = _f("fmap", {})


@_register
@dataclass
class Diagnostics(Message):
    """Per-step diagnostics of an agent. `values` holds named scalars (path_error, gamma, ...)."""

    KIND: ClassVar[str] = "diag"
    id: int = _f("int", lo=1)
    tick: int = _f("int", hi=2**53)
    t: float = _f("float", lo=0.0)
    values: dict = _f("fmap", {})
    qp_status: str = _f("str", "")
    qp_solve_us: float = _f("float", 0.0, lo=0.0)
    active: list = _f("ints", [])
    active_gamma: list = _f("ints", [])


@_register
@dataclass
class TargetState(Message):
    """A target's report: position and heading (broadcast at most 1 Hz over the lossy link)."""

    KIND: ClassVar[str] = "target"
    id: int = _f("int", lo=1)
    t: float = _f("float", lo=0.0)
    pose: list = _f("vec", length=3)
    seq: int = _f("int", 0, hi=2**53)


@_register
@dataclass
class Obstacles(Message):
    """Detections: per obstacle its id and the four corners of its bounding box (rows [x, y])."""

    KIND: ClassVar[str] = "obstacles"
    t: float = _f("float", lo=0.0)
    ids: list = _f("ints", [])
    corners: list = _f("mat", [])  # 4 rows per obstacle, in the order of `ids`
    observer: int = _f("int", 0)


@_register
@dataclass
class Priorities(Message):
    """Priority of each vehicle: `priorities[str(id)] = p` (larger is higher)."""

    KIND: ClassVar[str] = "priorities"
    t: float = _f("float", lo=0.0)
    priorities: dict = _f("imap", {})
    seq: int = _f("int", 0, hi=2**53)


@_register
@dataclass
class FleetControl(Message):
    """A request to the world: 'pause', 'resume' or 'stop'."""

    KIND: ClassVar[str] = "control"
    action: str = _f("str")
    source: str = _f("str", "")


@_register
@dataclass
class Event(Message):
    """A log line for people (fault, infeasible QP, priority change, link outage)."""

    KIND: ClassVar[str] = "event"
    t: float = _f("float", lo=0.0)
    level: str = _f("str", "info")
    source: str = _f("str", "")
    text: str = _f("str", "")


_PACKER = msgpack.Packer(use_bin_type=True)


def encode(msg: Message) -> bytes:
    """msgpack bytes of `msg` with its schema version and kind."""
    d = msg.to_dict()
    d["v"] = SCHEMA_VERSION
    d["k"] = msg.KIND
    return _PACKER.pack(d)


def decode(payload: bytes, expected: type[Message] | None = None) -> Message:
    """Decode and validate `payload`; raises DecodeError on anything but a valid message."""
    if len(payload) > 1 << 20:
        raise DecodeError("payload larger than 1 MiB")
    try:
        raw = msgpack.unpackb(payload, raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises several unrelated types
        raise DecodeError(f"not msgpack: {type(exc).__name__}") from None
    if not isinstance(raw, dict):
        raise DecodeError("not a map")
    if raw.get("v") != SCHEMA_VERSION:
        raise DecodeError(f"schema version {raw.get('v')!r}, expected {SCHEMA_VERSION}")
    cls = _REGISTRY.get(raw.get("k")) if isinstance(raw.get("k"), str) else None
    if cls is None:
        raise DecodeError(f"unknown kind {raw.get('k')!r}")
    if expected is not None and cls is not expected:
        raise DecodeError(f"kind {cls.KIND!r}, expected {expected.KIND!r}")
    kwargs = {}
    for f in fields(cls):
        if f.name not in raw:
            if f.default is MISSING and f.default_factory is MISSING:
                raise DecodeError(f"missing field {f.name!r}")
            continue
        kwargs[f.name] = _check(f.name, f.metadata["spec"], raw[f.name])
    unknown = set(raw) - {f.name for f in fields(cls)} - {"v", "k"}
    if unknown:
        raise DecodeError(f"unknown fields {sorted(unknown)}")
    msg = cls(**kwargs)
    if isinstance(msg, Obstacles) and len(msg.corners) != 4 * len(msg.ids):
        raise DecodeError("obstacles: need 4 corner rows per id")
    if isinstance(msg, Obstacles) and any(len(r) != 2 for r in msg.corners):
        raise DecodeError("obstacles: corner rows are [x, y]")
    return msg
