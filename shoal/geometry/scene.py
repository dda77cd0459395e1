"""What a run looks like on a map, from its scenario: path and lane polylines, barrier shapes.

Pure geometry shared by the Foxglove channels (shoal/foxglove/channels.py) and the plots
(shoal/results/plots.py).
Anything the scenario does not define (no path, an unbuildable table) is left out, never raised:
drawing must not fail a run that the controllers accepted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from shoal.defaults import setting
from shoal.errors import ScenarioError

PATH_SAMPLES = 200
ELLIPSE_SAMPLES = 32


@dataclass(frozen=True)
class BodyShape:
    """Barrier ellipse of a vehicle in its body frame: semi-axes (a along x, b) and offset."""

    a: float
    b: float
    offset: float = 0.0  # m ahead of the pose

    def outline(self, pose: list[float] | np.ndarray, n: int = ELLIPSE_SAMPLES) -> np.ndarray:
        """(n, 2) world points of the ellipse around pose [x, y, psi]."""
        return ellipse_outline([pose[0] + self.offset * math.cos(pose[2]),
                                pose[1] + self.offset * math.sin(pose[2])],
                               self.a, self.b, pose[2], n)


def ellipse_outline(center: Any, a: float, b: float, angle: float,
                    n: int = ELLIPSE_SAMPLES) -> np.ndarray:
    rho = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    c, s = math.cos(angle), math.sin(angle)
    ex, ey = a * np.cos(rho), b * np.sin(rho)
    return np.column_stack([center[0] + c * ex - s * ey, center[1] + s * ex + c * ey])


def path_polyline(table: dict[str, Any], n: int = PATH_SAMPLES) -> np.ndarray | None:
    """(n, 2) points of a vehicle's path table (one lap of a circle), or None."""
    from shoal.geometry.paths import path_from_table

    if not table:
        return None
    try:
        path = path_from_table(table, "path")
    except ScenarioError:
        return None
    length = 2.0 * math.pi * float(table["radius"]) if table.get("kind") == "circle" \
        else path.length
    if not math.isfinite(length) or length <= 0:
        return None
    return np.array([path.point(g) for g in np.linspace(0.0, length, n)])


def vehicle_paths(scenario: dict[str, Any]) -> dict[int, np.ndarray]:
    """Each vehicle's path as an (n, 2) polyline, for the vehicles that have one."""
    out = {}
    for v in scenario.get("vehicles", []):
        line = path_polyline(v.get("path", {}))
        if line is not None:
            out[int(v["id"])] = line
    return out


def build_paths(scenario: dict[str, Any]) -> dict[int, Any]:
    """Each vehicle's path object (point(gamma) gives its virtual point)."""
    from shoal.geometry.paths import path_from_table

    out = {}
    for v in scenario.get("vehicles", []):
        try:
            if v.get("path"):
                out[int(v["id"])] = path_from_table(v["path"], "path")
        except ScenarioError:
            pass
    return out


def lane_polylines(scenario: dict[str, Any], n: int = PATH_SAMPLES) -> dict[int, np.ndarray]:
    """Lane limits (B-splines) as (n, 2) points, by lane id."""
    from shoal.geometry.lanes import lanes_from_scenario

    try:
        lanes = lanes_from_scenario(scenario)
    except ScenarioError:
        return {}
    out = {}
    for lid, curve in lanes.items():
        t = curve.spline.t
        k = curve.spline.k
        out[lid] = np.asarray(curve.point(np.linspace(t[k], t[-k - 1], n)))
    return out


def body_shapes(scenario: dict[str, Any]) -> dict[int, BodyShape]:
    """Each vehicle's barrier shape: a circle of radius D_s/2 for the CPF controller (pairwise
    distance D_s), else the body ellipse `params.body_axes` or `safety.body_axes`."""
    out = {}
    for v in scenario.get("vehicles", []):
        if v.get("controller") == "cpf":
            r = float(setting(scenario, "cpf.safety_distance")) / 2.0
            out[int(v["id"])] = BodyShape(r, r)
            continue
        axes = v.get("params", {}).get("body_axes", setting(scenario, "safety.body_axes"))
        if isinstance(axes, list) and len(axes) == 2 and all(
                isinstance(x, (int, float)) and x > 0 for x in axes):
            out[int(v["id"])] = BodyShape(float(axes[0]), float(axes[1]),
                                          float(setting(scenario, "safety.body_offset")))
    return out
