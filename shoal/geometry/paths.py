"""Desired paths p_d(gamma) parametrised by arc length gamma (m).

Every path gives the point, its first and second derivative with respect to gamma, and its
length (inf for closed paths that repeat). B-splines use scipy's BSpline with clamped knots; the
spline parameter is mapped to arc length through a dense table (so v_d is in m/s on every path).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from shoal.errors import ScenarioError


class Path(Protocol):
    length: float  # arc length in m (inf for a circle followed forever)
    closed: bool

    def point(self, gamma: float) -> np.ndarray: ...
    def tangent(self, gamma: float) -> np.ndarray: ...  # d p_d / d gamma
    def curvature_vec(self, gamma: float) -> np.ndarray: ...  # d^2 p_d / d gamma^2


@dataclass
class Line:
    start: np.ndarray
    end: np.ndarray
    extend: bool = True  # beyond the end the line continues (gamma > length)
    closed: bool = False

    def __post_init__(self) -> None:
        self.start = np.asarray(self.start, float)
        self.end = np.asarray(self.end, float)
        d = self.end - self.start
        self.length = float(np.hypot(*d))
        if self.length <= 0:
            raise ValueError("line start and end coincide")
        self._dir = d / self.length

    def point(self, gamma: float) -> np.ndarray:
        return self.start + self._dir * gamma

    def tangent(self, gamma: float) -> np.ndarray:
        return self._dir.copy()

    def curvature_vec(self, gamma: float) -> np.ndarray:
        return np.zeros(2)


@dataclass
class Circle:
    """p_d(gamma) = c + R [cos(gamma/R + phase), s sin(gamma/R + phase)], s = +1 ccw, -1 cw."""

    center: np.ndarray
    radius: float
    phase: float = 0.0
    clockwise: bool = False
    closed: bool = True

    def __post_init__(self) -> None:
        self.center = np.asarray(self.center, float)
        if not self.radius > 0:
            raise ValueError("circle radius must be positive")
        self.length = float("inf")
        self._s = -1.0 if self.clockwise else 1.0

    def _angle(self, gamma: float) -> float:
        return self._s * gamma / self.radius + self.phase

    def point(self, gamma: float) -> np.ndarray:
        a = self._angle(gamma)
        return self.center + self.radius * np.array([np.cos(a), np.sin(a)])

    def tangent(self, gamma: float) -> np.ndarray:
        a = self._angle(gamma)
        return self._s * np.array([-np.sin(a), np.cos(a)])

    def curvature_vec(self, gamma: float) -> np.ndarray:
        a = self._angle(gamma)
        return -np.array([np.cos(a), np.sin(a)]) / self.radius


def clamped_knots(n_ctrl: int, degree: int) -> np.ndarray:
    """Clamped uniform knot vector on [0, 1] for n_ctrl control points."""
    inner = np.linspace(0.0, 1.0, n_ctrl - degree + 1)
    return np.concatenate([np.zeros(degree), inner, np.ones(degree)])


class BSplinePath:
    """Clamped B-spline through `control_points` of `degree`, parametrised by arc length."""

    closed = False

    def __init__(self, control_points: Any, degree: int = 3, samples: int = 2000) -> None:
        c = np.asarray(control_points, float)
        if c.ndim != 2 or c.shape[1] != 2:
            raise ValueError("control_points must be a list of [x, y]")
        if not 1 <= degree < len(c):
            raise ValueError(f"degree must be in [1, {len(c) - 1}] for {len(c)} control points")
        self.control_points, self.degree = c, degree
        from scipy.interpolate import BSpline  # only B-spline paths pay scipy's import (0.3 s)

        self.spline = BSpline(clamped_knots(len(c), degree), c, degree)
        self._d1 = self.spline.derivative(1)
        self._d2 = self.spline.derivative(2) if degree >= 2 else None
        u = np.linspace(0.0, 1.0, samples)
        speed = np.linalg.norm(self._d1(u), axis=1)
        s = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(u))])
        if speed.min() <= 1e-9:
            raise ValueError("B-spline has a point of zero speed (repeated control points?)")
        self._u, self._s = u, s
        self.length = float(s[-1])

    def param(self, gamma: float) -> float:
        """Spline parameter u in [0, 1] at arc length gamma (clipped to the ends)."""
        return float(np.interp(gamma, self._s, self._u))

    def point(self, gamma: float) -> np.ndarray:
        if gamma > self.length:  # continue straight past the end, like a road exit
            return self.spline(1.0) + self.tangent(self.length) * (gamma - self.length)
        if gamma < 0:
            return self.spline(0.0) + self.tangent(0.0) * gamma
        return np.asarray(self.spline(self.param(gamma)))

    def tangent(self, gamma: float) -> np.ndarray:
        u = self.param(min(max(gamma, 0.0), self.length))
        d = np.asarray(self._d1(u))
        return d / np.linalg.norm(d)

    def curvature_vec(self, gamma: float) -> np.ndarray:
        if self._d2 is None or gamma > self.length or gamma < 0:
            return np.zeros(2)
        u = self.param(gamma)
        d1, d2 = np.asarray(self._d1(u)), np.asarray(self._d2(u))
        sp = np.linalg.norm(d1)
        t = d1 / sp
        # d2p/ds2 = (d2 - (d2.t) t) / |d1|^2 for an arc-length reparametrisation
        return (d2 - np.dot(d2, t) * t) / sp**2


def path_from_table(table: dict[str, Any], key: str) -> Path:
    """Build a path from a scenario table; errors name `key` (e.g. 'vehicles[1].path')."""
    kind = table.get("kind")
    try:
        if kind == "line":
            return Line(np.asarray(table["start"], float), np.asarray(table["end"], float))
        if kind == "circle":
            return Circle(np.asarray(table["center"], float), float(table["radius"]),
                          float(table.get("phase", 0.0)), bool(table.get("clockwise", False)))
        if kind == "bspline":
            return BSplinePath(table["control_points"], int(table.get("degree", 3)))
    except KeyError as exc:
        raise ScenarioError(f"{key}.{exc.args[0]}", "required for this path kind") from None
    except (TypeError, ValueError) as exc:
        raise ScenarioError(key, str(exc)) from None
    raise ScenarioError(f"{key}.kind", f"unknown path kind {kind!r} (line, circle, bspline)")
