"""Thesis-style figures of one run, from its recording and scenario (matplotlib, PNG).

Each figure is drawn only when its data exist in the recording (Diagnostics `values` keys,
commands, states). File names (docs/operations.md):

    trajectories.png    paths, lane limits, obstacles, target, vehicle tracks and barrier shapes
    path_error.png      path-error norms (path_error; mpf_error for MPF)
    controls.png        commands with the saturation limits of the scenario's [world]
    path_variables.png  gamma_i and the coordination errors gamma_i - mean(gamma)
    consensus.png       consensus and correction terms (v_r, g_e, g_omega, consensus_error)
    barriers.png        barrier values (barrier_min_vehicle/lane/obstacle, min_distance)
    disturbance.png     disturbance estimates d_hat (and the scenario's constant current)
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from shoal.defaults import setting
from shoal.geometry.scene import body_shapes, lane_polylines, vehicle_paths  # noqa: E402
from shoal.results.recording import Recording  # noqa: E402

CORRECTION_TERMS = ("v_r", "g_e", "g_omega", "consensus_error", "correction")
BARRIERS = ("barrier_min_vehicle", "barrier_min_lane", "barrier_min_obstacle", "min_distance")
DISTURBANCES = ("d_hat_x", "d_hat_y", "d_hat_omega")
LABELS = {"v_r": r"$v_r$", "g_e": r"$g_e$", "g_omega": r"$g_\omega$",
          "consensus_error": "consensus error", "correction": "correction",
          "barrier_min_vehicle": "vehicles", "barrier_min_lane": "lanes",
          "barrier_min_obstacle": "obstacles", "min_distance": "min distance (m)",
          "d_hat_x": r"$\hat d_x$ (m/s)", "d_hat_y": r"$\hat d_y$ (m/s)",
          "d_hat_omega": r"$\hat d_\omega$ (rad/s)", "path_error": r"$\|e\|$ (m)",
          "mpf_error": r"$\|e\|$ MPF (m)"}


def _color(i: int) -> Any:
    return plt.get_cmap("tab10")(i % 10)


def _series(rec: Recording, name: str) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    out = {}
    for vid, d in sorted(rec.diagnostics.items()):
        if name in d.values and np.isfinite(d.values[name]).any():
            out[vid] = (d.t, d.values[name])
    return out


def _new(rows: int = 1, height: float = 2.6) -> tuple[Figure, np.ndarray]:
    fig, axes = plt.subplots(rows, 1, figsize=(7.5, 0.6 + height * rows), sharex=True,
                             squeeze=False)
    return fig, axes[:, 0]


def _finish(fig: Figure, axes: np.ndarray) -> Figure:
    axes[-1].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    return fig


def trajectories(rec: Recording, scenario: dict[str, Any]) -> Figure | None:
    if not rec.states:
        return None
    fig, ax = plt.subplots(figsize=(7.5, 7.0))
    ids = rec.vehicle_ids()
    color = {vid: _color(i) for i, vid in enumerate(ids)}
    for vid, pts in vehicle_paths(scenario).items():
        ax.plot(pts[:, 0], pts[:, 1], "--", color=color.get(vid, "grey"), lw=1, alpha=0.7)
    for k, pts in enumerate(lane_polylines(scenario).values()):
        ax.plot(pts[:, 0], pts[:, 1], "-", color="goldenrod", lw=2,
                label="lane limit" if k == 0 else None)
    for k, box in enumerate(rec.obstacles.values()):
        closed = np.vstack([box, box[:1]])
        ax.fill(closed[:, 0], closed[:, 1], color="grey", alpha=0.5,
                label="obstacle" if k == 0 else None)
    for tid, tg in rec.targets.items():
        ax.plot(tg.x, tg.y, ":", color="red", lw=1.5, label=f"target {tid}")
        ax.plot(tg.x[-1], tg.y[-1], "*", color="red", ms=12)
    shapes = body_shapes(scenario)
    for vid, s in sorted(rec.states.items()):
        c = color[vid]
        ax.plot(s.x, s.y, "-", color=c, lw=1.5, label=f"vehicle {vid}")
        ax.plot(s.x[0], s.y[0], "o", color=c, ms=5)
        if vid in shapes:
            outline = shapes[vid].outline([s.x[-1], s.y[-1], s.psi[-1]])
            ax.fill(outline[:, 0], outline[:, 1], color=c, alpha=0.3)
        ax.annotate("", xy=(s.x[-1] + np.cos(s.psi[-1]), s.y[-1] + np.sin(s.psi[-1])),
                    xytext=(s.x[-1], s.y[-1]), arrowprops={"arrowstyle": "->", "color": c})
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    return fig


def path_error(rec: Recording, scenario: dict[str, Any]) -> Figure | None:
    names = [n for n in ("path_error", "mpf_error") if rec.has_value(n)]
    if not names:
        return None
    fig, axes = _new(len(names))
    for ax, name in zip(axes, names, strict=True):
        for i, (vid, (t, v)) in enumerate(_series(rec, name).items()):
            ax.plot(t, v, color=_color(i), label=f"vehicle {vid}")
        ax.set_ylabel(LABELS[name])
        ax.set_yscale("log" if np.nanmin([np.nanmin(v) for _, v in
                                          _series(rec, name).values()]) > 0 else "linear")
    return _finish(fig, axes)


def controls(rec: Recording, scenario: dict[str, Any]) -> Figure | None:
    if not rec.commands:
        return None
    world = scenario.get("world", {})
    models = {int(v["id"]): v.get("model", "unicycle") for v in scenario.get("vehicles", [])}
    integrator = any(models.get(vid) == "integrator" for vid in rec.commands)
    fig, axes = _new(2)
    for i, (vid, c) in enumerate(sorted(rec.commands.items())):
        for k in (0, 1):
            axes[k].step(c.t, c.u[:, k], where="post", color=_color(i), label=f"vehicle {vid}")
    def limit(key: str) -> float | None:
        return float(world[key]) if key in world else None

    if integrator:
        labels = (r"$u_x$ (m/s)", r"$u_y$ (m/s)")
        u_max = limit("u_max")
        bounds = [(None if u_max is None else -u_max, u_max)] * 2
    else:
        labels = (r"$v_f$ (m/s)", r"$\omega$ (rad/s)")
        w_max = limit("omega_max")
        bounds = [(limit("v_min"), limit("v_max")), (None if w_max is None else -w_max, w_max)]
    for ax, label, (lo, hi) in zip(axes, labels, bounds, strict=True):
        ax.set_ylabel(label)
        for k, b in enumerate(v for v in (lo, hi) if v is not None):
            ax.axhline(b, color="k", ls="--", lw=1, label="saturation" if k == 0 else None)
    return _finish(fig, axes)


def path_variables(rec: Recording, scenario: dict[str, Any]) -> Figure | None:
    gammas = _series(rec, "gamma") or {vid: (p.t, p.gamma) for vid, p in rec.paths.items()}
    if not gammas:
        return None
    rows = 2 if len(gammas) > 1 else 1
    fig, axes = _new(rows)
    for i, (vid, (t, g)) in enumerate(sorted(gammas.items())):
        axes[0].plot(t, g, color=_color(i), label=f"vehicle {vid}")
    axes[0].set_ylabel(r"$\gamma_i$ (m)")
    if rows == 2:
        t0 = max(t[0] for t, _ in gammas.values())
        t1 = min(t[-1] for t, _ in gammas.values())
        grid = np.linspace(t0, t1, 400) if t1 > t0 else np.array([t0])
        interp = {vid: np.interp(grid, t, g) for vid, (t, g) in gammas.items()}
        mean = np.mean(list(interp.values()), axis=0)
        for i, (vid, g) in enumerate(sorted(interp.items())):
            axes[1].plot(grid, g - mean, color=_color(i), label=f"vehicle {vid}")
        axes[1].set_ylabel(r"$\gamma_i - \bar\gamma$ (m)")
    return _finish(fig, axes)


def _value_figure(rec: Recording, names: tuple[str, ...], zero_line: bool = False,
                  reference: dict[str, float] | None = None) -> Figure | None:
    present = [n for n in names if rec.has_value(n)]
    if not present:
        return None
    fig, axes = _new(len(present), height=2.0)
    for ax, name in zip(axes, present, strict=True):
        for i, (vid, (t, v)) in enumerate(_series(rec, name).items()):
            ax.plot(t, v, color=_color(i), label=f"vehicle {vid}")
        if zero_line:
            ax.axhline(0.0, color="k", lw=1, ls="--")
        if reference and name in reference:
            ax.axhline(reference[name], color="k", lw=1, ls=":", label="true")
        ax.set_ylabel(LABELS.get(name, name))
    return _finish(fig, axes)


def consensus(rec: Recording, scenario: dict[str, Any]) -> Figure | None:
    return _value_figure(rec, CORRECTION_TERMS)


def barriers(rec: Recording, scenario: dict[str, Any]) -> Figure | None:
    return _value_figure(rec, BARRIERS, zero_line=True)


def disturbance(rec: Recording, scenario: dict[str, Any]) -> Figure | None:
    world = scenario.get("world", {})
    current = setting(scenario, "world.current")
    ref = {"d_hat_x": float(current[0]), "d_hat_y": float(current[1]),
           "d_hat_omega": float(setting(scenario, "world.angular_disturbance"))} if world else None
    return _value_figure(rec, DISTURBANCES, reference=ref)


FIGURES: dict[str, Callable[[Recording, dict[str, Any]], Figure | None]] = {
    "trajectories": trajectories, "path_error": path_error, "controls": controls,
    "path_variables": path_variables, "consensus": consensus, "barriers": barriers,
    "disturbance": disturbance,
}


def write_plots(rec: Recording, scenario: dict[str, Any], out_dir: Path,
                dpi: int = 110) -> list[Path]:
    """Write every figure whose data exist as out_dir/<name>.png; returns the files."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, make in FIGURES.items():
        fig = make(rec, scenario)
        if fig is None:
            continue
        path = out_dir / f"{name}.png"
        fig.savefig(path, dpi=dpi)
        plt.close(fig)
        written.append(path)
    return written
