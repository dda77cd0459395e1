"""Foxglove json channels derived from fleet messages (schemas by their well-known names).

`FoxgloveConverter.convert(key, msg, t)` returns the json messages a person should see in
Foxglove for one raw fleet message: a list of (topic, schema_name, payload dict). The recorder
registers each topic lazily with `SCHEMAS[schema_name]` (jsonschema, message encoding json).

Topics (docs/operations.md):
    /tf                        foxglove.FrameTransforms  world -> vehicle/<id>, every tick
    /vehicle/<id>/pose         foxglove.PoseInFrame   every state
    /vehicle/<id>/fix          foxglove.LocationFix   with the vehicle's scene (<= SCENE_HZ),
                                                      frame vehicle/<id>, with heading
    /vehicle/<id>/diagnostics  shoal.Diagnostics      every Diagnostics message
    /scene/vehicle/<id>        foxglove.SceneUpdate   heading arrow, barrier outline, label,
                                                      virtual point (<= SCENE_HZ of sim time)
    /scene/map                 foxglove.SceneUpdate   paths and lane limits (first message,
                                                      then every MAP_PERIOD_S)
    /scene/target/<id>         foxglove.SceneUpdate   the target's pose
    /scene/obstacles           foxglove.SceneUpdate   detected boxes and fitted ellipses
    /events                    foxglove.Log           Event messages
    /priorities                shoal.Priorities       the supervisor's priority vector

Each scene topic's latest message holds the full state of what it draws, so a seek in
Foxglove (which replays the latest message per topic) shows everything.
"""

from __future__ import annotations

import json
import math
from typing import Any

import msgspec
import numpy as np

from proto import (
    Clock,
    Command,
    Diagnostics,
    Event,
    Message,
    Obstacles,
    PathInfo,
    Priorities,
    TargetState,
    VehicleState,
)
from shoal.defaults import setting
from shoal.geometry.scene import BodyShape, body_shapes, build_paths, lane_polylines, vehicle_paths
from shoal.mavlink.geo import Origin, geodetic_from_local, origin_of

SCENE_HZ = 2.0  # max rate of a vehicle's scene and fix, per sim second
DIAG_HZ = 5.0  # max rate of a vehicle's diagnostics json channel, per sim second
OBSTACLE_HZ = 2.0
MAP_PERIOD_S = 10.0
LOG_LEVELS = {"debug": 1, "info": 2, "warning": 3, "warn": 3, "error": 4, "fatal": 5}
PALETTE = [(0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16),
           (0.58, 0.4, 0.74), (0.55, 0.34, 0.29), (0.89, 0.47, 0.76), (0.5, 0.5, 0.5)]

_N = {"type": "number"}
_TIME = {"type": "object", "properties": {"sec": {"type": "integer"},
                                           "nsec": {"type": "integer"}}}
_VEC3 = {"type": "object", "properties": {k: _N for k in "xyz"}}
_QUAT = {"type": "object", "properties": {k: _N for k in "xyzw"}}
_POSE = {"type": "object", "properties": {"position": _VEC3, "orientation": _QUAT}}
_COLOR = {"type": "object", "properties": {k: _N for k in "rgba"}}


def _obj(title: str | None = None, **props: Any) -> dict[str, Any]:
    out: dict[str, Any] = {"type": "object", "properties": props}
    if title:
        out["title"] = title
    return out


def _arr(item: dict[str, Any]) -> dict[str, Any]:
    return {"type": "array", "items": item}


_ARROW = _obj(pose=_POSE, shaft_length=_N, shaft_diameter=_N, head_length=_N,
              head_diameter=_N, color=_COLOR)
_SHAPE = _obj(pose=_POSE, size=_VEC3, color=_COLOR)  # sphere, cube
_LINE = _obj(type={"type": "integer", "description": "0 strip, 1 loop, 2 list"}, pose=_POSE,
             thickness=_N, scale_invariant={"type": "boolean"}, points=_arr(_VEC3),
             color=_COLOR, colors=_arr(_COLOR), indices=_arr({"type": "integer"}))
_TEXT = _obj(pose=_POSE, billboard={"type": "boolean"}, font_size=_N,
             scale_invariant={"type": "boolean"}, color=_COLOR, text={"type": "string"})
_ENTITY = _obj(timestamp=_TIME, frame_id={"type": "string"}, id={"type": "string"},
               lifetime=_TIME, frame_locked={"type": "boolean"},
               metadata=_arr(_obj(key={"type": "string"}, value={"type": "string"})),
               arrows=_arr(_ARROW), cubes=_arr(_SHAPE), spheres=_arr(_SHAPE),
               cylinders=_arr(_obj()), lines=_arr(_LINE), triangles=_arr(_obj()),
               texts=_arr(_TEXT), models=_arr(_obj()))

SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.PoseInFrame": _obj("foxglove.PoseInFrame", timestamp=_TIME,
                                 frame_id={"type": "string"}, pose=_POSE),
    "foxglove.SceneUpdate": _obj(
        "foxglove.SceneUpdate",
        deletions=_arr(_obj(timestamp=_TIME, type={"type": "integer"},
                            id={"type": "string"})),
        entities=_arr(_ENTITY)),
    "foxglove.LocationFix": _obj(
        "foxglove.LocationFix", timestamp=_TIME, frame_id={"type": "string"}, latitude=_N,
        longitude=_N, altitude=_N, position_covariance=_arr(_N),
        position_covariance_type={"type": "integer"},
        heading={"type": "number", "description": "rad, clockwise from north"}),
    "foxglove.FrameTransforms": _obj(
        "foxglove.FrameTransforms", transforms=_arr(_obj(
            timestamp=_TIME, parent_frame_id={"type": "string"},
            child_frame_id={"type": "string"}, translation=_VEC3, rotation=_QUAT))),
    "foxglove.Log": _obj(
        "foxglove.Log", timestamp=_TIME,
        level={"type": "integer", "description": "1 debug, 2 info, 3 warning, 4 error, 5 fatal"},
        message={"type": "string"}, name={"type": "string"}, file={"type": "string"},
        line={"type": "integer"}),
    "shoal.Diagnostics": _obj(
        "shoal.Diagnostics", timestamp=_TIME, id={"type": "integer"},
        tick={"type": "integer"}, t=_N,
        values={"type": "object", "additionalProperties": _N,
                "description": "named scalars of the controller (path_error, gamma, ...)"},
        qp_status={"type": "string"}, qp_solve_us=_N, active=_arr({"type": "integer"}),
        active_gamma=_arr({"type": "integer"})),
    "shoal.Priorities": _obj(
        "shoal.Priorities", timestamp=_TIME, seq={"type": "integer"},
        priorities={"type": "object", "additionalProperties": {"type": "integer"},
                    "description": "vehicle id -> priority (larger is higher)"}),
}


def stamp(t: float) -> dict[str, int]:
    sec = int(math.floor(t))
    nsec = int(round((t - sec) * 1e9))
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return {"sec": sec, "nsec": nsec}


def quat_yaw(psi: float) -> dict[str, float]:
    return {"x": 0.0, "y": 0.0, "z": math.sin(psi / 2), "w": math.cos(psi / 2)}


def _pose(x: float, y: float, psi: float = 0.0) -> dict[str, Any]:
    return {"position": {"x": x, "y": y, "z": 0.0}, "orientation": quat_yaw(psi)}


def _color(rgb: tuple[float, float, float], a: float = 1.0) -> dict[str, float]:
    return {"r": rgb[0], "g": rgb[1], "b": rgb[2], "a": a}


def _line(points: np.ndarray, rgb: tuple[float, float, float], loop: bool = False,
          thickness: float = 0.1, a: float = 1.0) -> dict[str, Any]:
    return {"type": 1 if loop else 0, "pose": _pose(0.0, 0.0), "thickness": thickness,
            "scale_invariant": False, "color": _color(rgb, a), "colors": [], "indices": [],
            "points": [{"x": float(p[0]), "y": float(p[1]), "z": 0.0} for p in points]}


def entity(eid: str, t: float, **prims: list[dict[str, Any]]) -> dict[str, Any]:
    e: dict[str, Any] = {"timestamp": stamp(t), "frame_id": "world", "id": eid,
                         "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False,
                         "metadata": []}
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts",
                 "models"):
        e[kind] = prims.get(kind, [])
    return e


def scene(*entities: dict[str, Any]) -> dict[str, Any]:
    return {"deletions": [], "entities": list(entities)}


def _arrow(x: float, y: float, psi: float, rgb: tuple[float, float, float],
           length: float = 2.0) -> dict[str, Any]:
    return {"pose": _pose(x, y, psi), "shaft_length": 0.7 * length,
            "shaft_diameter": 0.1 * length, "head_length": 0.3 * length,
            "head_diameter": 0.25 * length, "color": _color(rgb)}


def _sphere(x: float, y: float, size: float, rgb: tuple[float, float, float],
            a: float = 1.0) -> dict[str, Any]:
    return {"pose": _pose(x, y), "size": {"x": size, "y": size, "z": size},
            "color": _color(rgb, a)}


def _text(x: float, y: float, text: str) -> dict[str, Any]:
    return {"pose": _pose(x, y + 1.5), "billboard": True, "font_size": 14.0,
            "scale_invariant": True, "color": _color((1.0, 1.0, 1.0)), "text": text}


def topics_of(scenario: dict[str, Any]) -> list[tuple[str, str]]:
    """(topic, schema name) of every channel a run of `scenario` can have."""
    out = [("/tf", "foxglove.FrameTransforms"), ("/scene/map", "foxglove.SceneUpdate"),
           ("/scene/obstacles", "foxglove.SceneUpdate"), ("/events", "foxglove.Log"),
           ("/priorities", "shoal.Priorities")]
    for v in scenario.get("vehicles", []):
        vid = int(v["id"])
        out += [(f"/vehicle/{vid}/pose", "foxglove.PoseInFrame"),
                (f"/vehicle/{vid}/fix", "foxglove.LocationFix"),
                (f"/vehicle/{vid}/diagnostics", "shoal.Diagnostics"),
                (f"/scene/vehicle/{vid}", "foxglove.SceneUpdate")]
    out += [(f"/scene/target/{int(t.get('id', i + 1))}", "foxglove.SceneUpdate")
            for i, t in enumerate(scenario.get("targets", []))]  # the world's target ids
    return out


def vehicle_frame(vid: int) -> str:
    return f"vehicle/{vid}"


def frame_transform(state: VehicleState) -> dict[str, Any]:
    """world -> vehicle/<id>: the vehicle's pose (x east, y north, heading psi)."""
    x, y, psi = state.pose
    return {"timestamp": stamp(state.t), "parent_frame_id": "world",
            "child_frame_id": vehicle_frame(state.id),
            "translation": {"x": x, "y": y, "z": 0.0}, "rotation": quat_yaw(psi)}


def compass_heading(psi: float) -> float:
    """LocationFix.heading: rad clockwise from north in [0, 2 pi) of psi (from east, CCW)."""
    return (math.pi / 2.0 - psi) % (2.0 * math.pi)


class FoxgloveConverter:
    """Turns raw fleet messages into Foxglove json messages; keeps per-topic throttles."""

    def __init__(self, scenario: dict[str, Any], origin: Origin | None = None) -> None:
        """`origin`: the geodetic origin of the fixes, default the scenario's world.origin."""
        self.scenario = scenario
        self.origin = origin if origin is not None else origin_of(scenario)
        ids = [int(v["id"]) for v in scenario.get("vehicles", [])]
        self._color = {vid: PALETTE[i % len(PALETTE)] for i, vid in enumerate(ids)}
        self._shapes: dict[int, BodyShape] = body_shapes(scenario)
        self._paths = build_paths(scenario)
        self._gamma: dict[int, float] = {}
        self._virtual: dict[int, tuple[float, float]] = {}  # from PathInfo.extra xd, yd
        self._last_scene: dict[str, float] = {}
        self._next_map = -math.inf
        self._map_lines: list[dict[str, Any]] | None = None

    def _due(self, topic: str, t: float, hz: float) -> bool:
        last = self._last_scene.get(topic)
        if last is not None and t - last < 1.0 / hz - 1e-9 and t >= last:
            return False
        self._last_scene[topic] = t
        return True

    def convert(self, key: str, msg: Message, t: float) -> list[tuple[str, str, dict]]:
        out: list[tuple[str, str, dict]] = []
        if t >= self._next_map:
            self._next_map = t + MAP_PERIOD_S
            out.append(("/scene/map", "foxglove.SceneUpdate", self.map_scene(t)))
        if isinstance(msg, Clock):  # the world's tick: every measurement of it
            if msg.states:
                out.append(("/tf", "foxglove.FrameTransforms",
                            {"transforms": [frame_transform(s) for s in msg.states]}))
            for state in msg.states:
                out.extend(self._state(state))
            for part in (*msg.targets, *msg.detections):
                out.extend(self.convert(key, part, t))
        elif isinstance(msg, VehicleState):
            out.append(("/tf", "foxglove.FrameTransforms",
                        {"transforms": [frame_transform(msg)]}))
            out.extend(self._state(msg))
        elif isinstance(msg, Command):
            if msg.diag is not None:
                out.extend(self.convert(key, msg.diag, t))
        elif isinstance(msg, Diagnostics):
            if "gamma" in msg.values:
                self._gamma[msg.id] = msg.values["gamma"]
            topic = f"/vehicle/{msg.id}/diagnostics"
            if self._due(topic, msg.t, DIAG_HZ):
                out.append((topic, "shoal.Diagnostics", {"timestamp": stamp(msg.t),
                                                         **msg.to_dict()}))
        elif isinstance(msg, PathInfo):
            self._gamma[msg.id] = msg.gamma
            if "xd" in msg.extra and "yd" in msg.extra:
                self._virtual[msg.id] = (msg.extra["xd"], msg.extra["yd"])
        elif isinstance(msg, TargetState):
            x, y, psi = msg.pose
            red = (0.9, 0.1, 0.1)
            out.append((f"/scene/target/{msg.id}", "foxglove.SceneUpdate", scene(entity(
                f"target/{msg.id}", msg.t, arrows=[_arrow(x, y, psi, red, 3.0)],
                spheres=[_sphere(x, y, 1.0, red)], texts=[_text(x, y, f"target {msg.id}")]))))
        elif isinstance(msg, Obstacles):
            if self._due("/scene/obstacles", msg.t, OBSTACLE_HZ):
                out.append(("/scene/obstacles", "foxglove.SceneUpdate", self._obstacles(msg)))
        elif isinstance(msg, Priorities):
            out.append(("/priorities", "shoal.Priorities", {
                "timestamp": stamp(msg.t), "seq": msg.seq, "priorities": dict(msg.priorities)}))
        elif isinstance(msg, Event):
            out.append(("/events", "foxglove.Log", {
                "timestamp": stamp(msg.t), "level": LOG_LEVELS.get(msg.level.lower(), 2),
                "message": msg.text, "name": msg.source, "file": "", "line": 0}))
        return out

    def _state(self, msg: VehicleState) -> list[tuple[str, str, dict]]:
        x, y, psi = msg.pose
        out: list[tuple[str, str, dict]] = [
            (f"/vehicle/{msg.id}/pose", "foxglove.PoseInFrame",
             {"timestamp": stamp(msg.t), "frame_id": "world", "pose": _pose(x, y, psi)})]
        topic = f"/scene/vehicle/{msg.id}"
        if not self._due(topic, msg.t, SCENE_HZ):
            return out
        rgb = self._color.get(msg.id, PALETTE[0])
        prims: dict[str, list[dict[str, Any]]] = {
            "arrows": [_arrow(x, y, psi, rgb)], "texts": [_text(x, y, f"vehicle {msg.id}")],
            "lines": [], "spheres": []}
        shape = self._shapes.get(msg.id)
        if shape is not None:
            prims["lines"].append(_line(shape.outline(msg.pose), rgb, loop=True,
                                        thickness=0.05))
        vp = self.virtual_point(msg.id)
        if vp is not None:
            prims["spheres"].append(_sphere(vp[0], vp[1], 0.6, rgb, 0.6))
        out.append((topic, "foxglove.SceneUpdate",
                    scene(entity(f"vehicle/{msg.id}", msg.t, **prims))))
        lat, lon = geodetic_from_local(x, y, self.origin)
        out.append((f"/vehicle/{msg.id}/fix", "foxglove.LocationFix", {
            "timestamp": stamp(msg.t), "frame_id": vehicle_frame(msg.id), "latitude": lat,
            "longitude": lon, "altitude": self.origin.alt, "position_covariance": [0.0] * 9,
            "position_covariance_type": 0, "heading": compass_heading(psi)}))
        return out

    def virtual_point(self, vid: int) -> tuple[float, float] | None:
        if vid in self._virtual:
            return self._virtual[vid]
        path, gamma = self._paths.get(vid), self._gamma.get(vid)
        if path is None or gamma is None:
            return None
        p = path.point(gamma)
        return float(p[0]), float(p[1])

    def map_scene(self, t: float) -> dict[str, Any]:
        if self._map_lines is None:
            lines = [_line(pts, self._color.get(vid, PALETTE[0]), a=0.6)
                     for vid, pts in vehicle_paths(self.scenario).items()]
            lines += [_line(pts, (0.9, 0.9, 0.2), thickness=0.15)
                      for pts in lane_polylines(self.scenario).values()]
            self._map_lines = lines
        return scene(entity("map", t, lines=self._map_lines))

    def _obstacles(self, msg: Obstacles) -> dict[str, Any]:
        from shoal.geometry.ellipse import fit_to_box
        from shoal.geometry.scene import ellipse_outline

        ratio = float(setting(self.scenario, "safety.obstacle_axis_ratio"))
        grey, orange = (0.7, 0.7, 0.7), (1.0, 0.55, 0.0)
        lines = []
        for i in range(len(msg.ids)):
            box = np.asarray(msg.corners[4 * i:4 * i + 4], float)
            lines.append(_line(box, grey, loop=True, thickness=0.1))
            try:
                e = fit_to_box(box, ratio)
            except ValueError:
                continue
            lines.append(_line(ellipse_outline(e.center, e.axes[0], e.axes[1], e.angle),
                               orange, loop=True, thickness=0.05))
        return scene(entity("obstacles", msg.t, lines=lines))


class JsonChannels:
    """Writes converter output to an `mcap.writer.Writer`: one json channel per topic,
    registered on first use with its jsonschema (SCHEMAS[schema_name])."""

    def __init__(self, writer: Any) -> None:
        self.writer = writer
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}

    def channel(self, topic: str, schema_name: str) -> int:
        cid = self._channels.get(topic)
        if cid is None:
            sid = self._schemas.get(schema_name)
            if sid is None:
                sid = self.writer.register_schema(
                    name=schema_name, encoding="jsonschema",
                    data=json.dumps(SCHEMAS[schema_name]).encode())
                self._schemas[schema_name] = sid
            cid = self.writer.register_channel(topic=topic, message_encoding="json",
                                               schema_id=sid)
            self._channels[topic] = cid
        return cid

    def write(self, topic: str, schema_name: str, payload: dict[str, Any], log_time: int,
              publish_time: int) -> None:
        self.writer.add_message(channel_id=self.channel(topic, schema_name), log_time=log_time,
                                publish_time=publish_time, data=_JSON.encode(payload))


# compact JSON (msgspec: about 10x json.dumps); numpy scalars become plain numbers
_JSON = msgspec.json.Encoder(enc_hook=lambda x: x.item() if isinstance(x, np.generic) else
                             x.tolist() if isinstance(x, np.ndarray) else _unencodable(x))


def encode_json(payload: dict[str, Any]) -> bytes:
    """A converter payload as compact json bytes (what the json channels carry)."""
    return _JSON.encode(payload)


def _unencodable(x: Any) -> Any:
    raise TypeError(f"{type(x).__name__} is not JSON serializable")
