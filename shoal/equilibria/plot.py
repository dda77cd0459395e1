"""Figures: phase portrait with barriers and equilibria, and the Q-function (Fig. 5.13)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from shoal.control.rk4 import rk4
from shoal.equilibria.analysis import Analysis  # noqa: E402
from shoal.equilibria.problem import QuadraticProblem  # noqa: E402
from shoal.equilibria.simulator import single_cbf_closed_loop  # noqa: E402


def _barriers(ax, problem: QuadraticProblem) -> None:
    t = np.linspace(0, 2 * np.pi, 200)
    for H, c in zip(problem.cbf_hessians, problem.cbf_centers, strict=True):
        L = np.linalg.cholesky(np.linalg.inv(H[:2, :2]))
        pts = c[:2, None] + L @ np.vstack([np.cos(t), np.sin(t)])
        ax.fill(pts[0], pts[1], color="0.8", edgecolor="k")


def plot_analysis(problem: QuadraticProblem, a: Analysis, out: str) -> None:
    fig, (ax, aq) = plt.subplots(1, 2, figsize=(11, 5))
    _barriers(ax, problem)
    if problem.n == 2 and len(problem.cbf_hessians) == 1:
        c = problem.cbf_centers[0]
        r = 2.5 / np.sqrt(np.min(np.linalg.eigvalsh(problem.cbf_hessians[0])))
        ang = np.linspace(0, 2 * np.pi, 16, endpoint=False)
        X0 = c + r * np.c_[np.cos(ang), np.sin(ang)]
        X0 = X0[problem.barrier_values(X0)[:, 0] > 0]
        traj = rk4(lambda X: single_cbf_closed_loop(problem, X), X0, 0.02, 1000)
        for k in range(X0.shape[0]):
            ax.plot(traj[:, k, 0], traj[:, k, 1], lw=0.8, color="tab:blue")
    for cb in a.cbfs:
        for p in cb.points:
            ax.plot(p.x[0], p.x[1], "o", ms=8, color="tab:red",
                    mfc="tab:red" if p.stable else "white")
    ax.plot(*problem.clf_center[:2], "k*", ms=10)
    ax.set_aspect("equal")
    ax.set_title("phase portrait (x1, x2): stable filled, unstable hollow")
    pen = problem.pencil(0)
    lam_max = max([10.0] + [2 * p.lam for p in a.cbfs[0].points])
    lams = np.linspace(-lam_max / 4, lam_max, 2000)
    with np.errstate(all="ignore"):
        qs = np.array([pen.q(x) if abs(np.linalg.det(pen.P(x))) > 1e-12 else np.nan
                       for x in lams])
    aq.semilogy(lams, qs, label="q(lambda)")
    aq.axhline(1.0, color="k", lw=0.8)
    for lo, hi in a.cbfs[0].q.nsd:
        aq.axvspan(max(lo, lams[0]), min(hi, lams[-1]), color="tab:green", alpha=0.15)
    for p in a.cbfs[0].points:
        aq.plot(p.lam, 1.0, "o", color="tab:red", mfc="tab:red" if p.stable else "white")
    aq.set_xlabel("lambda")
    aq.set_title("Q-function of cbf 0 (green: S NSD)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def plot_trajectory(problem: QuadraticProblem, traj: np.ndarray, out: str) -> None:
    fig, ax = plt.subplots(figsize=(6, 6))
    _barriers(ax, problem)
    ax.plot(traj[:, 0], traj[:, 1], color="tab:blue")
    ax.plot(traj[0, 0], traj[0, 1], "go")
    ax.plot(*problem.clf_center[:2], "k*", ms=10)
    ax.set_aspect("equal")
    fig.savefig(out, dpi=110)
    plt.close(fig)
