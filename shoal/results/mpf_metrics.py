"""MPF comparison metrics (thesis sec. 3.5): pure functions of sampled time series.

All take sample times `t` (s, increasing) and a start time `t0` that ends the transient; only
samples with t >= t0 count.
- steady_error: mean and max of an error norm.
- chattering: total variation per minute, sum |x_k+1 - x_k| / (T / 60 s), of each column
  (units of the signal per minute); summed over columns for a multi-column signal.
- control_effort: mean squared deviation of the command from its own steady mean, per minute:
  (1/T_min) integral |u - mean(u)|^2 dt (trapezoid), summed over the command's columns. It
  measures how hard the controller works around the cruise command, not the cruise itself
  (every controller cruises at about v_d).
- disturbance_estimate_error: mean norm of (estimate - truth), relative to |truth| if asked.
- coordination_error_max: max over time of max_i,j |gamma_i - gamma_j|.
"""

from __future__ import annotations

import numpy as np


def _after(t: np.ndarray, x: np.ndarray, t0: float) -> tuple[np.ndarray, np.ndarray]:
    t, x = np.asarray(t, float), np.asarray(x, float)
    keep = t >= t0
    if keep.sum() < 2:
        raise ValueError(f"fewer than two samples after t0 = {t0}")
    return t[keep], x[keep]


def steady_error(t: np.ndarray, err_norm: np.ndarray, t0: float) -> tuple[float, float]:
    """(mean, max) of an error norm after the transient."""
    _, e = _after(t, err_norm, t0)
    return float(e.mean()), float(e.max())


def chattering(t: np.ndarray, x: np.ndarray, t0: float) -> float:
    """Total variation per minute of a signal (columns summed)."""
    ts, xs = _after(t, x, t0)
    tv = np.abs(np.diff(xs, axis=0)).sum()
    return float(tv / ((ts[-1] - ts[0]) / 60.0))


def control_effort(t: np.ndarray, u: np.ndarray, t0: float) -> float:
    """(1/T_min) integral |u - mean(u)|^2 dt after the transient."""
    ts, us = _after(t, u, t0)
    dev = us - us.mean(axis=0)
    sq = (dev ** 2).reshape(len(ts), -1).sum(axis=1)
    return float(np.trapezoid(sq, ts) / ((ts[-1] - ts[0]) / 60.0))


def disturbance_estimate_error(t: np.ndarray, d_hat: np.ndarray, d_true: np.ndarray, t0: float,
                               relative: bool = False) -> float:
    """Mean |d_hat - d_true| after the transient (d_true: one vector or one per sample)."""
    keep = np.asarray(t, float) >= t0
    d_hat = np.asarray(d_hat, float)[keep]
    d_true = np.broadcast_to(np.asarray(d_true, float), np.asarray(d_hat).shape) \
        if np.ndim(d_true) == 1 else np.asarray(d_true, float)[keep]
    err = np.linalg.norm(d_hat - d_true, axis=1)
    if relative:
        err = err / np.linalg.norm(d_true, axis=1)
    return float(err.mean())


def coordination_error_max(t: np.ndarray, gammas: np.ndarray, t0: float) -> float:
    """max_t max_i,j |gamma_i - gamma_j| after the transient; gammas is (samples, vehicles)."""
    _, g = _after(t, gammas, t0)
    return float((g.max(axis=1) - g.min(axis=1)).max())
