"""Planar frames: rotation R(phi), the planar cross product S(w) and angle wrapping, used by
every controller, the world and the bridges (thesis sec. 2.3: R(phi) maps body to world)."""

from __future__ import annotations

import math
from typing import TypeVar

import numpy as np

A = TypeVar("A", float, np.ndarray)


def rot(phi: float) -> np.ndarray:
    """R(phi) = [[cos, -sin], [sin, cos]]."""
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s], [s, c]])


def skew(w: float) -> np.ndarray:
    """S(w) = [[0, -w], [w, 0]] (planar cross product with w e_z)."""
    return np.array([[0.0, -w], [w, 0.0]])


def wrap_angle(angle: A) -> A:
    """Wrap to [-pi, pi), elementwise for arrays."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi
