"""The classical fixed-step Runge-Kutta 4 integrator: the world's vehicle dynamics and the
closed-loop simulations of chapter 5 both step with it."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def rk4_step(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, dt: float) -> np.ndarray:
    """One step of length dt of x_dot = f(x)."""
    k1 = f(x)
    k2 = f(x + 0.5 * dt * k1)
    k3 = f(x + 0.5 * dt * k2)
    k4 = f(x + dt * k3)
    return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def rk4(rhs: Callable[[np.ndarray], np.ndarray], z0: np.ndarray, dt: float, steps: int
        ) -> np.ndarray:
    """The states at every step (steps + 1 rows) of z_dot = rhs(z) from z0."""
    out = np.empty((steps + 1,) + np.shape(z0))
    z = np.array(z0, float)
    out[0] = z
    for k in range(steps):
        z = rk4_step(rhs, z, dt)
        out[k + 1] = z
    return out
