"""The world's stand-in for the perception node of sec. 4.1.3: obstacle vessels within a sensor
range of a vehicle are "detected" as the four corners of their bounding box.

Obstacles come from the scenario's [[obstacles]] tables (docs/safety.md):
  id (default index+1), center [x, y] (m), length, width (m), heading (rad, default 0),
  velocity [vx, vy] (m/s, default [0, 0]: the obstacle drifts at constant velocity).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from shoal.errors import ScenarioError

OBSTACLE_KEYS = {"id", "center", "length", "width", "heading", "velocity", "name"}


@dataclass(frozen=True)
class Obstacle:
    id: int
    center: np.ndarray  # at t = 0
    length: float
    width: float
    heading: float
    velocity: np.ndarray


def _numbers(table: dict[str, Any], name: str, key: str, n: int, default: Any = None) -> Any:
    val = table.get(name, default)
    if val is None:
        raise ScenarioError(f"{key}.{name}", "required")
    arr = np.asarray(val, dtype=object)
    if arr.shape != ((n,) if n else ()) or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and np.isfinite(x)
            for x in arr.ravel()):
        raise ScenarioError(f"{key}.{name}", f"expected {n or 1} finite number(s), got {val!r}")
    return np.asarray(val, float)


def obstacles_from_scenario(scenario: dict[str, Any]) -> list[Obstacle]:
    """Validate and read the [[obstacles]] tables (errors name e.g. 'obstacles[0].length')."""
    out: list[Obstacle] = []
    seen: set[int] = set()
    for i, t in enumerate(scenario.get("obstacles", [])):
        key = f"obstacles[{i}]"
        for k in t:
            if k not in OBSTACLE_KEYS:
                known = ", ".join(sorted(OBSTACLE_KEYS))
                raise ScenarioError(f"{key}.{k}", f"unknown key ({known})")
        oid = t.get("id", i + 1)
        if isinstance(oid, bool) or not isinstance(oid, int) or oid in seen:
            raise ScenarioError(f"{key}.id", f"expected a unique integer, got {oid!r}")
        seen.add(oid)
        length, width = (float(_numbers(t, k, key, 0)) for k in ("length", "width"))
        for name, v in (("length", length), ("width", width)):
            if v <= 0:
                raise ScenarioError(f"{key}.{name}", "must be positive")
        out.append(Obstacle(oid, _numbers(t, "center", key, 2), length, width,
                            float(_numbers(t, "heading", key, 0, 0.0)),
                            _numbers(t, "velocity", key, 2, [0.0, 0.0])))
    return out


def obstacle_poses(obstacles: list[Obstacle], t: float) -> np.ndarray:
    """(M, 3) poses [x, y, heading] at time t (constant velocity)."""
    if not obstacles:
        return np.zeros((0, 3))
    center = np.array([o.center for o in obstacles]) + np.array([o.velocity for o in obstacles]) * t
    return np.c_[center, [o.heading for o in obstacles]]


def box_corners_many(poses: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """(M, 4, 2) corners of M boxes, poses (M, 3), sizes (M, 2) [length, width]: `box_corners`
    for all at once (same corner order)."""
    half = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]])[None] * sizes[:, None] / 2
    cos, sin = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    return poses[:, None, :2] + np.stack([cos * half[..., 0] - sin * half[..., 1],
                                          sin * half[..., 0] + cos * half[..., 1]], axis=-1)


def detect_obstacles(vehicle_poses: np.ndarray, obstacle_poses: np.ndarray,
                     obstacle_sizes: np.ndarray, obstacle_ids: list[int],
                     sensor_range: float) -> list[dict[int, np.ndarray]]:
    """Per vehicle (in the order of `vehicle_poses`, (N, 3)), the obstacles whose nearest box
    corner or centre is within `sensor_range` of the vehicle position: id -> 4x2 corners.
    `obstacle_sizes` is (M, 2) [length, width]. All N x M distances in one numpy pass."""
    vehicle_poses = np.atleast_2d(np.asarray(vehicle_poses, float))
    poses = np.atleast_2d(np.asarray(obstacle_poses, float))
    if len(obstacle_ids) != len(poses):
        raise ValueError(f"{len(obstacle_ids)} obstacle ids for {len(poses)} obstacle poses")
    corners = box_corners_many(poses, np.atleast_2d(np.asarray(obstacle_sizes, float)))
    pts = np.concatenate([corners, corners.mean(axis=1, keepdims=True)], axis=1)  # (M, 5, 2)
    gap = pts[None] - vehicle_poses[:, None, None, :2]
    seen = np.sqrt((gap * gap).sum(axis=-1)).min(axis=-1) <= sensor_range  # (N, M)
    return [{obstacle_ids[m]: corners[m] for m in np.flatnonzero(row)} for row in seen]


def detect_from_scenario(obstacles: list[Obstacle], vehicle_poses: np.ndarray, t: float,
                         sensor_range: float) -> list[dict[int, np.ndarray]]:
    """`detect_obstacles` for the scenario obstacles at time t."""
    if not obstacles:
        return [{} for _ in np.atleast_2d(vehicle_poses)]
    sizes = np.array([[o.length, o.width] for o in obstacles])
    return detect_obstacles(vehicle_poses, obstacle_poses(obstacles, t), sizes,
                            [o.id for o in obstacles], sensor_range)
