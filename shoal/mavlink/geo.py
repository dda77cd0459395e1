"""Local frame <-> geodetic and MAVLink angle conventions. Pure functions.

Shoal's local frame: x = East, y = North (m), psi = heading from East counter-clockwise (rad).
MAVLink: NED (x North, y East, z Down), yaw from North clockwise, headings in centidegrees.
Latitude/longitude come from a local tangent plane at a geodetic origin using the WGS84 radii
of curvature at the origin's latitude: exact to well under 1 m within a few km of the origin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from shoal.defaults import SECTIONS, setting
from shoal.errors import ScenarioError, ShoalError
from shoal.geometry.frames import wrap_angle

WGS84_A = 6378137.0  # semi-major axis, m
WGS84_E2 = 6.69437999014e-3  # first eccentricity squared


@dataclass(frozen=True)
class Origin:
    """Geodetic origin of the local frame (degrees, metres above the ellipsoid)."""

    lat: float
    lon: float
    alt: float = 0.0

    def radii(self) -> tuple[float, float]:
        """(meridional M, prime vertical N) radii of curvature at the origin latitude, m."""
        s = math.sin(math.radians(self.lat))
        w = 1.0 - WGS84_E2 * s * s
        return WGS84_A * (1.0 - WGS84_E2) / w**1.5, WGS84_A / math.sqrt(w)

    def as_list(self) -> list[float]:
        return [self.lat, self.lon, self.alt]


DEFAULT_ORIGIN = Origin(*SECTIONS["world"]["origin"])  # Porto de Leixoes


def _checked(values: list[float]) -> str | None:
    """Why `values` is not [lat, lon(, alt)] in degrees and metres, or None."""
    if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
        return "expected LAT,LON in degrees"
    if not -89.0 <= values[0] <= 89.0 or not -180.0 <= values[1] <= 180.0:
        return "latitude in [-89, 89], longitude in [-180, 180]"
    return None


def parse_origin(text: str) -> Origin:
    """'LAT,LON' or 'LAT,LON,ALT' in degrees (south and west negative)."""
    parts = [p.strip() for p in text.split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ShoalError(f"--origin {text!r}: expected LAT,LON in degrees") from None
    problem = _checked(values)
    if problem:
        raise ShoalError(f"--origin {text!r}: {problem}")
    return Origin(*values)


def origin_of(scenario: dict, override: str | None = None) -> Origin:
    """The run's origin: `override` (an --origin LAT,LON[,ALT]) else the scenario's
    world.origin [lat, lon, alt] (docs/scenarios.md)."""
    if override:
        return parse_origin(override)
    values = [float(v) for v in setting(scenario, "world.origin")]
    problem = _checked(values)
    if problem:
        raise ScenarioError("world.origin", f"{values!r}: {problem}")
    return Origin(*values)


def origin_text(origin: Origin) -> str:
    """LAT,LON,ALT as --origin takes it (repr: exact round trip)."""
    return f"{origin.lat!r},{origin.lon!r},{origin.alt!r}"


def geodetic_from_local(x: float, y: float, origin: Origin) -> tuple[float, float]:
    """(lat, lon) in degrees of the local point x east, y north (m)."""
    m, n = origin.radii()
    lat = origin.lat + math.degrees(y / m)
    lon = origin.lon + math.degrees(x / (n * math.cos(math.radians(origin.lat))))
    return lat, (lon + 180.0) % 360.0 - 180.0


def local_from_geodetic(lat: float, lon: float, origin: Origin) -> tuple[float, float]:
    """Inverse of geodetic_from_local: (x east, y north) in m."""
    m, n = origin.radii()
    dlon = (lon - origin.lon + 180.0) % 360.0 - 180.0
    return (math.radians(dlon) * n * math.cos(math.radians(origin.lat)),
            math.radians(lat - origin.lat) * m)


def ned_from_local(x: float, y: float) -> tuple[float, float]:
    """(north, east) of the local point (x east, y north)."""
    return y, x


def yaw_ned(psi: float) -> float:
    """MAVLink yaw (from North, clockwise, rad in [-pi, pi)) of a heading psi from East CCW."""
    return wrap_angle(math.pi / 2.0 - psi)


def heading_cdeg(psi: float) -> int:
    """Compass heading in centidegrees [0, 35999] (GLOBAL_POSITION_INT.hdg)."""
    return int(round(math.degrees(yaw_ned(psi)) * 100.0)) % 36000


def velocity_en(model: str, psi: float, vel: list[float]) -> tuple[float, float]:
    """Ground velocity (east, north) in m/s: vel = [v_f, omega] (unicycle) or [vx, vy]."""
    if model == "integrator":
        return float(vel[0]), float(vel[1])
    return vel[0] * math.cos(psi), vel[0] * math.sin(psi)
