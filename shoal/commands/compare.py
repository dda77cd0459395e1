"""`shoal compare SCENARIO --controllers nominal,fosm,fosm-do`: run each MPF controller through
the full multi-process fleet on the same seed, print a table, write DIR/compare.json and
DIR/mpf_error.png (thesis Fig. 3.7). Keys: docs/mpf.md."""

from __future__ import annotations

import argparse
import datetime as dt
import json
from pathlib import Path
from typing import Any

import numpy as np

from agents.controllers import MPF_CONTROLLERS
from shoal import scenario as scenario_mod
from shoal.errors import ScenarioError
from shoal.fleet.launcher import Launcher, RunOptions

KEYS = ("mpf_error_steady_mean", "mpf_error_steady_max", "chattering", "effort",
        "disturbance_estimate_error")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("compare", help="run several MPF controllers on the same seed and "
                                       "compare them",
                       description="Run SCENARIO once per controller through the multi-process "
                                   "fleet (one RUN_DIR per controller under DIR); write "
                                   "DIR/compare.json and DIR/mpf_error.png.")
    p.add_argument("scenario", type=Path, help="scenario TOML, e.g. scenarios/mpf_auv.toml")
    p.add_argument("--controllers", default=",".join(MPF_CONTROLLERS),
                   help="comma-separated controller names (default nominal,fosm,fosm-do)")
    p.add_argument("--seed", type=int, help="random seed, the same for every controller")
    p.add_argument("--duration", type=float, help="sim seconds of each run")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key for every run (repeatable)")
    p.add_argument("--out", type=Path, help="DIR (default runs/compare-<scenario>-<timestamp>/)")
    p.set_defaults(func=_compare)


def parse_controllers(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise ScenarioError("--controllers", "give at least one controller name")
    for n in names:
        if n not in MPF_CONTROLLERS:
            raise ScenarioError("--controllers", f"unknown MPF controller {n!r} "
                                                 f"(one of {', '.join(MPF_CONTROLLERS)})")
    if len(set(names)) != len(names):
        raise ScenarioError("--controllers", "a controller is named twice")
    return names


def controller_sets(scenario: dict[str, Any], name: str) -> list[str]:
    """--set items that make every vehicle run `name` (a vehicle's own `controller` included)."""
    return [f'controller.name="{name}"'] + [f'vehicles.{i}.controller="{name}"'
                                            for i in range(len(scenario["vehicles"]))]


def _mean(values: list[Any]) -> float | None:
    return float(np.mean(values)) if values and all(v is not None for v in values) else None


def aggregate(summary: dict[str, Any]) -> dict[str, Any]:
    """One controller's compare.json entry: the MPF vehicle metrics averaged over vehicles."""
    rows = [r for r in summary["vehicles"] if "mpf_error_steady_mean" in r]
    if not rows:
        raise ScenarioError("vehicles", "no vehicle ran an MPF controller")
    out: dict[str, Any] = {k: _mean([r[k] for r in rows]) for k in KEYS if k != "chattering"}
    out["chattering"] = {c: _mean([r["chattering"][c] for r in rows])
                         for c in ("v", "omega", "w")}
    out["coordination_error_max"] = summary.get("coordination_error_max")
    return {k: out[k] for k in (*KEYS, "coordination_error_max")}


def error_norms(run_dir: Path, summary: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """(t, mean over the MPF vehicles of |e|) from the agents' series files."""
    ids = [r["id"] for r in summary["vehicles"] if "mpf_error_steady_mean" in r]
    ts, es = [], []
    for i in ids:
        with np.load(run_dir / "series" / f"agent-{i}.npz") as z:
            ts.append(z["t"])
            es.append(z["v_mpf_error"])
    n = min(len(t) for t in ts)
    return ts[0][:n], np.mean([e[:n] for e in es], axis=0)


def plot_errors(curves: dict[str, tuple[np.ndarray, np.ndarray]], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.2), constrained_layout=True)
    for name, (t, e) in curves.items():
        ax.semilogy(t, np.maximum(e, 1e-4), label=name, lw=1)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(r"$\|e\|$ (m)")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fmt(x: Any, spec: str = ".3f") -> str:
    return "-" if x is None else format(x, spec)


def print_table(results: dict[str, dict[str, Any]]) -> None:
    head = (f"{'controller':<10} {'e mean':>8} {'e max':>8} {'chat v':>8} {'chat om':>8} "
            f"{'chat w':>8} {'effort':>8} {'d err':>8} {'coord':>8}")
    print(head)
    for name, r in results.items():
        c = r["chattering"]
        print(f"{name:<10} {_fmt(r['mpf_error_steady_mean']):>8} "
              f"{_fmt(r['mpf_error_steady_max']):>8} {_fmt(c['v']):>8} {_fmt(c['omega']):>8} "
              f"{_fmt(c['w']):>8} {_fmt(r['effort']):>8} "
              f"{_fmt(r['disturbance_estimate_error'], '.4f'):>8} "
              f"{_fmt(r['coordination_error_max']):>8}")
    print("e: steady MPF error norm (m); chat: total variation per minute of v (m/s), "
          "omega (rad/s), sliding term w; effort (m/s)^2+(rad/s)^2; d err: |d_hat - current| "
          "(m/s); coord: max |gamma_i - gamma_j| (m)")


def _compare(args: argparse.Namespace) -> int:
    names = parse_controllers(args.controllers)
    base = scenario_mod.load(args.scenario, args.sets)  # bad input fails before any run
    out = args.out or Path("runs") / (f"compare-{base['name']}-"
                                      f"{dt.datetime.now().strftime('%Y%m%d-%H%M%S')}")
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, dict[str, Any]] = {}
    curves: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    runs: dict[str, str] = {}
    for name in names:
        opts = RunOptions(scenario=args.scenario, sets=[*args.sets, *controller_sets(base, name)],
                          duration=args.duration, seed=args.seed, out=out / name, quiet=True)
        launcher = Launcher(opts)
        print(f"{name}: running {launcher.scenario['run']['duration']:g} s in {launcher.run_dir}",
              flush=True)
        code = launcher.run()
        if code != 0:
            return code
        results[name] = aggregate(launcher.summary)
        curves[name] = error_norms(launcher.run_dir, launcher.summary)
        runs[name] = str(launcher.run_dir)
    doc = {"scenario": base["name"], "seed": base["run"]["seed"] if args.seed is None
           else args.seed, "runs": runs, "controllers": results}
    (out / "compare.json").write_text(json.dumps(doc, indent=2))
    plot_errors(curves, out / "mpf_error.png", f"{base['name']}: MPF error norm")
    print_table(results)
    print(f"results: {out}/ (compare.json, mpf_error.png, one run directory per controller)")
    return 0
