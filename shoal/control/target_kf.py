"""Target velocity Kalman filter (3.28), thesis sec. 3.3.1, on filterpy's KalmanFilter.

Model: p_t_dot = v_t, psi_t_dot = omega_t, v_t_dot = a_t, omega_t_dot = alpha_t, with the
accelerations zero-mean Gaussian, held constant over each step (ZOH discretisation by
scipy.signal.cont2discrete), so Q = G diag(Sigma_p, sigma_p) G^T. State [x, y, psi, vx, vy, omega];
measured: [x, y, psi]. Predict every control step, update only on a new target report. The
heading residual is wrapped. A report is applied at the step it is delivered (its latency,
at most a few tenths of a second, is not compensated).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from filterpy.kalman import KalmanFilter
from scipy.signal import cont2discrete

from shoal.geometry.frames import wrap_angle


@dataclass(frozen=True)
class TargetKFConfig:
    accel_var: tuple[float, float] = (0.1, 0.1)  # Sigma_p^2, (m/s^2)^2
    alpha_var: float = 1e-4  # sigma_p^2, (rad/s^2)^2
    meas_var: tuple[float, float] = (0.1, 0.1)  # Sigma_m^2, m^2
    heading_var: float = 1e-4  # sigma_m^2, rad^2
    p0_std: tuple[float, float, float, float] = (2.0, 1.0, 0.1, 0.1)  # m, rad, m/s, rad/s
    timeout: float = 10.0  # s without a report => treat the target as fixed


def zoh_model(dt: float, cfg: TargetKFConfig) -> tuple[np.ndarray, np.ndarray]:
    """(F, Q) of (3.28) discretised with a zero-order hold over dt."""
    a = np.zeros((6, 6))
    a[:3, 3:] = np.eye(3)
    b = np.zeros((6, 3))
    b[3:, :] = np.eye(3)
    f, g, *_ = cont2discrete((a, b, np.eye(6), np.zeros((6, 3))), dt, method="zoh")
    q = g @ np.diag([*cfg.accel_var, cfg.alpha_var]) @ g.T
    return f, q


@dataclass
class TargetEstimate:
    pose: np.ndarray  # [x, y, psi] used by the law
    v: np.ndarray  # v_t estimate, inertial, m/s (zero while fixed)
    omega: float  # omega_t estimate, rad/s (zero while fixed)
    fixed: bool  # no report for more than `timeout` s (or none yet): stationary target


class TargetKF:
    """KF (3.28) plus the 'no message for more than timeout s => fixed target' rule."""

    def __init__(self, cfg: TargetKFConfig | None = None, prior: np.ndarray | None = None) -> None:
        self.cfg = cfg or TargetKFConfig()
        self.kf = KalmanFilter(dim_x=6, dim_z=3)
        self.kf.H = np.hstack([np.eye(3), np.zeros((3, 3))])
        self.kf.R = np.diag([*self.cfg.meas_var, self.cfg.heading_var])
        self.started = False
        self.last_rx: float | None = None
        self.last_seq: int | None = None
        self._dt: float | None = None
        self._hold = np.zeros(3) if prior is None else np.asarray(prior, float)[:3].copy()

    def _start(self, z: np.ndarray) -> None:
        s = self.cfg.p0_std
        self.kf.x = np.array([[z[0]], [z[1]], [z[2]], [0.0], [0.0], [0.0]])
        self.kf.P = np.diag(np.array([s[0], s[0], s[1], s[2], s[2], s[3]]) ** 2)
        self.started = True

    def predict(self, dt: float) -> None:
        if not self.started:
            return
        if dt != self._dt:
            self.kf.F, self.kf.Q = zoh_model(dt, self.cfg)
            self._dt = dt
        self.kf.predict()
        self.kf.x[2, 0] = wrap_angle(self.kf.x[2, 0])

    def update(self, pose: np.ndarray, t_rx: float, seq: int | None = None) -> None:
        """Apply one delivered report [x, y, psi] (ignored if `seq` was already applied)."""
        if seq is not None and seq == self.last_seq:
            return
        self.last_seq, self.last_rx = seq, t_rx
        z = np.asarray(pose, float)[:3]
        if not self.started:
            self._start(z)
            return
        # Wrap the heading residual: shift the measured heading next to the prediction.
        z_col = z.reshape(3, 1).copy()
        z_col[2, 0] = self.kf.x[2, 0] + wrap_angle(z[2] - self.kf.x[2, 0])
        self.kf.update(z_col)
        self.kf.x[2, 0] = wrap_angle(self.kf.x[2, 0])

    def estimate(self, t: float) -> TargetEstimate:
        """Current estimate. While fixed, the pose is frozen where it was when reports stopped."""
        x, y, psi, vx, vy, omega, fixed = self.estimate_xy(t)
        return TargetEstimate(np.array([x, y, psi]), np.array([vx, vy]), omega, fixed)

    def estimate_xy(self, t: float) -> tuple[float, float, float, float, float, float, bool]:
        """`estimate` in plain floats: (x, y, psi, vx, vy, omega, fixed)."""
        if self.last_rx is None or t - self.last_rx > self.cfg.timeout:
            x, y, psi = self._hold.tolist()
            return x, y, psi, 0.0, 0.0, 0.0, True
        x, y, psi, vx, vy, omega = self.kf.x[:, 0].tolist()
        self._hold = np.array([x, y, psi])
        return x, y, psi, vx, vy, omega, False
