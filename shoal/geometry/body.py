"""Vehicle body ellipses from the scenario (docs/safety.md): per-vehicle `params.body_axes` and
`params.body_offset`, else the [controller] table, else [safety] defaults."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from shoal.defaults import setting
from shoal.errors import ScenarioError
from shoal.geometry.ellipse import Ellipse, check_body_axes
from shoal.geometry.frames import rot


@dataclass(frozen=True)
class VehicleBody:
    axes: np.ndarray  # [a along body x, b], m (4.8); a != b (remark after 4.10)
    offset: float  # m ahead of the pose p where the ellipse is centred

    def center(self, pose: np.ndarray) -> np.ndarray:
        return np.asarray(pose[:2], float) + rot(pose[2]) @ [self.offset, 0.0]

    def pose(self, pose: np.ndarray) -> np.ndarray:
        """[x, y, heading] of the ellipse centre."""
        return np.r_[self.center(pose), pose[2]]

    def ellipse(self, pose: np.ndarray) -> Ellipse:
        return Ellipse.make(self.center(pose), self.axes, float(pose[2]))


def vehicle_body(vehicle: dict[str, Any], scenario: dict[str, Any], key: str) -> VehicleBody:
    params = dict(scenario.get("controller", {}))
    params.update(vehicle.get("params", {}))
    where = f"{key}.params.body_axes" if "body_axes" in params else "safety.body_axes"
    raw = params.get("body_axes", setting(scenario, "safety.body_axes"))
    try:
        axes = check_body_axes(np.asarray(raw, float))
    except (TypeError, ValueError) as exc:
        raise ScenarioError(where, str(exc)) from None
    off = params.get("body_offset", setting(scenario, "safety.body_offset"))
    if isinstance(off, bool) or not isinstance(off, (int, float)) or not np.isfinite(off):
        raise ScenarioError(f"{key}.params.body_offset", f"expected a number, got {off!r}")
    return VehicleBody(axes, float(off))
