"""Safety with stale neighbour information (docs/faults.md).

A barrier that uses a neighbour's last reported position must hold for wherever the neighbour
may be now. Since its message of age `age` s, a neighbour with speed at most `v_max` (m/s) can
have moved at most v_max * age: avoiding the disc of that radius around its last known position
is guaranteed safe. These pure functions give the grown distance / disc; the controllers use
them in place of the nominal ones for a neighbour heard too long ago.
"""

from __future__ import annotations

import math

import numpy as np


def reach_radius(age: float, v_max: float, horizon: float = 0.0) -> float:
    """Distance a vehicle of speed <= v_max can cover in `age` (+ `horizon`) seconds."""
    if not (math.isfinite(age) and math.isfinite(v_max)) or v_max < 0:
        raise ValueError(f"reach_radius: age {age!r} and v_max {v_max!r} must be finite, "
                         "v_max >= 0")
    return v_max * (max(0.0, age) + max(0.0, horizon))


def inflated_distance(d_safe: float, age: float, v_max: float, horizon: float = 0.0) -> float:
    """Safety distance to a neighbour last heard `age` s ago: d_safe + its reachable radius."""
    return d_safe + reach_radius(age, v_max, horizon)


def reachable_ellipse(axes: np.ndarray | tuple[float, float], age: float, v_max: float,
                      omega_max: float, horizon: float = 0.0) -> np.ndarray:
    """Semi-axes of an ellipse, centred at the last known position with the last known heading,
    that holds the body ellipse E (semi-axes a >= b) wherever it went since: moved by at most
    r = v_max (age + horizon), turned by at most delta = omega_max (age + horizon).

    Support functions (ours, no library offers this bound): E turned by theta has support
    h_E(psi - theta), and |dh_E/dpsi| <= L = (a^2 - b^2) / (2 b), so every turned copy plus the
    disc of radius r lies in E + disc(r + L delta), which the scaled ellipse
    (1 + (r + L delta) / b) E contains. When that is wider than the disc of radius a + r (which
    holds any heading) the disc's axes are returned instead."""
    ax = np.asarray(axes, float)
    a, b = float(ax.max()), float(ax.min())
    r = reach_radius(age, v_max, horizon)
    delta = reach_radius(age, omega_max, horizon)
    grow = r + (a * a - b * b) / (2.0 * b) * delta
    scaled = ax * (1.0 + grow / b)
    disc = reachable_disc(ax, age, v_max, horizon)
    return np.full(2, disc) if scaled.min() >= disc else scaled


def reachable_disc(axes: np.ndarray | tuple[float, float], age: float, v_max: float,
                   horizon: float = 0.0) -> float:
    """Radius of the disc, centred at the last known position, that holds the body ellipse of
    semi-axes `axes` wherever it went since: the body may also have turned, so it lies within
    max(axes) of its centre, which lies within the reachable radius of the last position."""
    return float(np.max(axes)) + reach_radius(age, v_max, horizon)
