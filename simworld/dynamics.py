"""Vehicle dynamics of the world (pure numpy, vectorised over the fleet).

Unicycle with disturbances (2.20):  p_dot = R(psi) [v, 0] + d_v,  psi_dot = omega + d_omega,
with an inner-loop autopilot modelled as a first-order lag of time constant tau toward the
saturated command (tau = 0: perfect tracking). Integrator (sec. 4.3): p_dot = sat(u).
State rows: [x, y, psi, v, omega]; for an integrator v, omega hold the velocity [vx, vy].
Integration: classic fixed-step RK4, the command and the disturbance held over the step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shoal.control.rk4 import rk4_step
from shoal.geometry.frames import wrap_angle


@dataclass
class FleetModel:
    integrator: np.ndarray  # (N,) bool: x_dot = u model
    v_min: float
    v_max: float
    omega_max: float
    u_max: float
    tau: float  # autopilot lag, s

    def saturate(self, u: np.ndarray) -> np.ndarray:
        """Actuator saturation of commands (N, 2)."""
        uni = np.column_stack([np.clip(u[:, 0], self.v_min, self.v_max),
                               np.clip(u[:, 1], -self.omega_max, self.omega_max)])
        integ = np.clip(u, -self.u_max, self.u_max)
        return np.where(self.integrator[:, None], integ, uni)

    def derivative(self, x: np.ndarray, u_sat: np.ndarray, d_v: np.ndarray,
                   d_omega: np.ndarray) -> np.ndarray:
        """x_dot for states (N, 5), saturated commands (N, 2), current (N, 2), d_omega (N,)."""
        dx = np.empty_like(x)
        vel = x[:, 3:5] if self.tau > 0 else u_sat
        dx[:, 0] = vel[:, 0] * np.cos(x[:, 2]) + d_v[:, 0]  # (2.20)
        dx[:, 1] = vel[:, 0] * np.sin(x[:, 2]) + d_v[:, 1]
        dx[:, 2] = vel[:, 1] + d_omega
        if self.tau > 0:
            dx[:, 3:5] = (u_sat - vel) / self.tau
        else:
            dx[:, 3:5] = 0.0
        if self.integrator.any():
            integ = self.integrator
            dx[integ, 0:2] = u_sat[integ]
            dx[integ, 2:5] = 0.0
        return dx

    def step(self, x: np.ndarray, u_sat: np.ndarray, d_v: np.ndarray, d_omega: np.ndarray,
             dt: float) -> np.ndarray:
        """One RK4 step of length dt with saturated commands `u_sat` (see `saturate`)."""
        out = rk4_step(lambda z: self.derivative(z, u_sat, d_v, d_omega), x, dt)
        if self.tau <= 0:
            out[:, 3:5] = u_sat
        elif self.integrator.any():
            out[self.integrator, 3:5] = u_sat[self.integrator]
        out[:, 2] = wrap_angle(out[:, 2])
        return out


@dataclass
class GaussMarkovGust:
    """First-order Gauss-Markov gust added to the constant current: g_dot = -g/tau + w,
    discretised exactly: g_{k+1} = a g_k + sigma sqrt(1 - a^2) n_k, a = exp(-dt/tau)."""

    sigma: float
    tau: float
    rng: np.random.Generator

    def step(self, g: np.ndarray, dt: float) -> np.ndarray:
        if self.sigma <= 0:
            return g
        a = np.exp(-dt / self.tau)
        return a * g + self.sigma * np.sqrt(1 - a * a) * self.rng.standard_normal(g.shape)
