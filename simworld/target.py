"""The target vehicle's guidance: a vector field converging to a circle (thesis sec. 3.3).

Vector field (course-angle form, after Nelson et al., "Vector field path following for miniature
air vehicles", 2007): with r = p - c, d = |r| and lambda = atan2(r_y, r_x), the desired heading is

    psi_d = lambda + s (pi/2 + atan(k_field (d - R)))        s = -1 clockwise, +1 counter-clockwise

On the circle it is the tangent (lambda - pi/2 when clockwise); far outside it points at the
centre, at the centre it points outward. The unicycle command is

    v = speed,   omega = clip(s speed / R + k_heading wrap(psi_d - psi), -omega_max, omega_max)

(the feed-forward s v / R is the turn rate of the circle itself, so on the circle the heading
error stays zero). Units: m, s, rad; headings counter-clockwise from East.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from shoal.errors import ScenarioError
from shoal.geometry.frames import wrap_angle

TARGET_KEYS = {"id", "start", "center", "radius", "speed", "clockwise", "report_rate",
               "k_field", "k_heading", "omega_max", "name"}


@dataclass(frozen=True)
class CircleTarget:
    center: np.ndarray
    radius: float = 60.0
    speed: float = 0.5
    clockwise: bool = True
    k_field: float = 0.05  # 1/m: at 20 m off the circle the field turns 45 deg toward it
    k_heading: float = 0.5  # 1/s
    omega_max: float = 0.5  # rad/s

    def desired_heading(self, p: np.ndarray) -> float:
        r = np.asarray(p[:2], float) - self.center
        s = -1.0 if self.clockwise else 1.0
        d = float(np.hypot(*r))
        return float(np.arctan2(r[1], r[0]) + s * (np.pi / 2 + np.arctan(self.k_field
                                                                          * (d - self.radius))))

    def command(self, pose: np.ndarray) -> np.ndarray:
        """Pose [x, y, psi] -> unicycle command [v, omega]."""
        s = -1.0 if self.clockwise else 1.0
        err = wrap_angle(self.desired_heading(pose) - float(pose[2]))
        omega = s * self.speed / self.radius + self.k_heading * err
        return np.array([self.speed, float(np.clip(omega, -self.omega_max, self.omega_max))])


def target_command(pose: np.ndarray, target: CircleTarget) -> np.ndarray:
    """Pure function pose -> [v, omega] for the world's target unicycle."""
    return target.command(pose)


def target_from_table(table: dict[str, Any], key: str) -> CircleTarget:
    """Build and validate a [[targets]] table; errors name `key` (e.g. 'targets[0]')."""
    for k in table:
        if k not in TARGET_KEYS:
            raise ScenarioError(f"{key}.{k}", "unknown key")

    def num(name: str, default: float, positive: bool = True) -> float:
        v = table.get(name, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
            raise ScenarioError(f"{key}.{name}", f"expected a number, got {v!r}")
        if positive and not v > 0:
            raise ScenarioError(f"{key}.{name}", "must be positive")
        return float(v)

    def vec(name: str, default: list[float], n: tuple[int, ...]) -> np.ndarray:
        v = table.get(name, default)
        if not isinstance(v, list) or len(v) not in n or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            raise ScenarioError(f"{key}.{name}", f"expected a list of {n[-1]} numbers")
        return np.asarray(v, float)

    if "start" not in table:
        raise ScenarioError(f"{key}.start", "required: [x, y, heading]")
    vec("start", [], (2, 3))
    cw = table.get("clockwise", True)
    if not isinstance(cw, bool):
        raise ScenarioError(f"{key}.clockwise", "expected true or false")
    num("report_rate", 1.0)
    return CircleTarget(center=vec("center", [0.0, 0.0], (2,)), radius=num("radius", 60.0),
                        speed=num("speed", 0.5), clockwise=cw, k_field=num("k_field", 0.05),
                        k_heading=num("k_heading", 0.5), omega_max=num("omega_max", 0.5))
