"""In-process `Controller.step` cost per controller, before and after the step optimisation.

Run: .venv/bin/python -m benchmarks.controllers [--samples N] [--out FILE] [--only NAME ...]
                                              [--baseline DIR]

Every case is a small closed loop built here from a scenario dict (no scenario file): the
vehicles' controllers are stepped on changing observations (unicycles integrated along the
exact arc of their command, integrators by x += u dt; each vehicle hears its neighbours'
PathInfo of the previous step), so the QPs meet active and inactive rows. At every step each
vehicle's observation is given to two controllers built from the same tables: the reference
implementation (tests/reference, the code before the optimisation) and the current one; both
are timed (time.perf_counter around `step`, interleaved, so load drifts hit both alike) and
their outputs compared. The reference output drives the loop. With --baseline DIR (a source
tree, e.g. `git archive REV | tar -x -C DIR`) the controllers of that tree take the
reference's place: old against new, interleaved in one run (its modules are imported under
their own names, `baseline.` + name; an import its code makes only at call time gets the
current tree's module).

Shares (a separate pass on fresh controllers, instrumented with time.perf_counter wrappers
around the calls, exclusive time; the wrappers add about 0.3 us per call): barrier
evaluation (the lane, pair and obstacle barrier functions), QP solve (piqp's `solve`), QP
set-up (the QP-building functions and the wrapper around piqp, less the solve) and the rest.

Prints a table (p50/p99 in us, reference and current, the ratio of the p50s, the largest
output difference) and writes JSON (default benchmarks/results/controllers.json). Speeds on a
shared 2-core machine are indicative: the `uptime` load is printed with them.
"""

from __future__ import annotations

import argparse
import copy
import importlib
import json
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.controller import Neighbour, Observation, TargetReport
from agents.controllers import CONTROLLERS
from shoal import scenario as sc

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))  # the reference package lives with the tests

REFERENCE = {  # controller name -> class in the reference package (tests/reference)
    "pf": "reference.ctrl_pf:PathFollowing",
    "clf_nominal": "reference.ctrl_clf:ClfNominal",
    "clf_adaptive": "reference.ctrl_clf:ClfAdaptive",
    "clf_rotating": "reference.ctrl_clf:ClfRotating",
    "nominal": "reference.ctrl_mpf:NominalMPF",
    "fosm": "reference.ctrl_mpf:RmpfFosm",
    "fosm-do": "reference.ctrl_mpf:RmpfFosmDo",
    "cpf": "reference.ctrl_cpf:CooperativePathFollowing",
    "safety_filter": "reference.ctrl_safety_filter:SafetyFilter",
    "clf_cbf": "reference.ctrl_clf_cbf:ClfCbfPathFollowing",
}


def _cls(spec: str) -> type:
    module, name = spec.split(":")
    return getattr(importlib.import_module(module), name)


# ---------------------------------------------------------------- scenarios (dicts, no files)

def _spline_points(f: Callable[[float], tuple[float, float]], n: int = 11) -> list[list[float]]:
    return [[round(x, 4), round(y, 4)] for x, y in (f(s) for s in np.linspace(0.0, 1.0, n))]


def road_scenario() -> dict[str, Any]:
    """A T junction bounded by 3 lane-limit B-splines of 11 control points each; 3 road
    vehicles at 6 and 8 m/s, 100 Hz, clf_cbf: each has 2 neighbours and 3 lanes."""
    def kerb(sign: float) -> Callable[[float], tuple[float, float]]:
        # from far along the main road (x = sign 90, y = -5) round the corner down the branch
        def f(s: float) -> tuple[float, float]:
            if s < 0.5:
                return sign * (90.0 - 170.0 * s), -5.0  # x: 90 -> 5
            return sign * 5.0, -5.0 - 170.0 * (s - 0.5)  # y: -5 -> -90
        return f
    lanes = [
        {"id": 1, "name": "north", "degree": 3,
         "control_points": _spline_points(lambda s: (-90.0 + 180.0 * s, 5.0))},
        {"id": 2, "name": "south-west kerb", "degree": 3, "control_points": _spline_points(
            kerb(-1.0))},
        {"id": 3, "name": "south-east kerb", "degree": 3, "control_points": _spline_points(
            kerb(1.0))},
    ]
    vehicles = [
        {"id": 1, "type": "road", "start": [-30.0, -2.0, 0.0], "params": {"v_d": 6.0},
         "path": {"kind": "bspline", "degree": 3, "control_points": [
             [-30.0, -2.0], [-10.0, -2.0], [0.0, -2.0], [10.0, -2.0], [45.0, -2.0]]}},
        {"id": 2, "type": "road", "start": [2.0, -30.0, 1.5708], "params": {"v_d": 8.0},
         "path": {"kind": "bspline", "degree": 3, "control_points": [
             [2.0, -30.0], [2.0, -15.0], [2.0, -4.0], [1.0, 1.5], [-6.0, 2.0], [-45.0, 2.0]]}},
        {"id": 3, "type": "road", "start": [30.0, 2.0, 3.1416], "params": {"v_d": 6.0},
         "path": {"kind": "bspline", "degree": 3, "control_points": [
             [30.0, 2.0], [10.0, 2.0], [0.0, 2.0], [-10.0, 2.0], [-45.0, 2.0]]}},
    ]
    return {"run": {"duration": 12.0, "control_rate": 100.0, "physics_rate": 100.0},
            "network": {"path_rate": 100.0},
            "world": {"v_max": 10.0, "v_min": -1.0, "omega_max": 6.28},
            "safety": {"body_axes": [2.0, 1.2], "body_offset": 0.0},
            "controller": {"name": "clf_cbf", "eps": [1.5, 0.0], "k_e": 1.0, "alpha": 50.0,
                           "beta_vehicle": 1.0, "beta_lane": 5.0, "q": 100.0, "margin": 0.1,
                           "v_max": 10.0, "omega_max": 3.0},
            "lanes": lanes, "vehicles": vehicles}


def cpf_scenario() -> dict[str, Any]:
    """8 integrators on straight paths through one point (each has 7 neighbours), 50 Hz."""
    vehicles = []
    for i in range(8):
        a = np.pi / 8 * i
        d = np.array([np.cos(a), np.sin(a)]) * (12.0 if i % 2 == 0 else -12.0)
        vehicles.append({"id": i + 1, "model": "integrator", "priority": 8 - i,
                         "start": [float(d[0]), float(d[1])],
                         "path": {"kind": "line", "start": [float(d[0]), float(d[1])],
                                  "end": [float(-d[0]), float(-d[1])]}})
    return {"run": {"duration": 30.0, "control_rate": 50.0, "physics_rate": 50.0},
            "network": {"path_rate": 50.0}, "cpf": {"safety_distance": 1.0},
            "controller": {"name": "cpf", "v_d": 2.0, "theta_max": 4.0},
            "vehicles": vehicles}


def pf_scenario() -> dict[str, Any]:
    return {"run": {"control_rate": 10.0},
            "controller": {"name": "pf", "kp": [0.5, 0.5], "v_d": 1.0, "k_e": 0.5},
            "vehicles": [{"id": 1, "start": [22.0, -5.0, 1.0],
                          "path": {"kind": "circle", "center": [0.0, 0.0], "radius": 20.0}}]}


def mpf_scenario(name: str) -> dict[str, Any]:
    """3 AUVs following circles around a target moving on a 60 m circle, 1 Hz reports."""
    vehicles = [{"id": i + 1, "start": [40.0 + 5 * i, -20.0 + 3 * i, 0.3 * i],
                 "gamma0": 10.0 * i,
                 "path": {"kind": "circle", "center": [0.0, 0.0], "radius": 25.0}}
                for i in range(3)]
    return {"run": {"control_rate": 10.0}, "world": {"current": [0.1, 0.1]},
            "controller": {"name": name, "kp": [0.2, 0.2], "eps": [1.0, 0.0], "k_e": 2.0,
                           "v_d": 1.0, "rho": 0.2, "eps_w": 0.5, "k_c": 0.1},
            "targets": [{"id": 100, "start": [60.0, 0.0, -np.pi / 2]}],
            "vehicles": vehicles}


def safety_filter_scenario() -> dict[str, Any]:
    return {"run": {"control_rate": 10.0},
            "safety": {"body_axes": [2.0, 1.0], "body_offset": 1.0,
                       "obstacle_axis_ratio": 0.6},
            "controller": {"name": "safety_filter", "kp": [0.5, 0.5], "eps": [1.0, 0.0],
                           "v_d": 1.5, "k_e": 0.5, "beta": 1.0, "margin": 2.0},
            "vehicles": [{"id": 1, "type": "vessel", "start": [0.0, 0.0, 0.0],
                          "goals": [[120.0, 0.0], [120.0, 70.0]]}]}


OBSTACLES = [  # safety_filter: (center, length, width, heading) of the obstacle boxes
    ((40.0, 1.0), 12.0, 5.0, 0.3), ((75.0, -2.0), 8.0, 4.0, -0.2), ((100.0, 3.0), 6.0, 6.0, 0.0)]


def clf_scenario(name: str) -> dict[str, Any]:
    return {"run": {"control_rate": 10.0},
            "controller": {"clf_hessian": [[6.0, 0.0], [0.0, 1.0]], "p": 1.0, "alpha": 1.0,
                           "beta": 1.0, "kappa": 5.0, "p1": 5.0, "p2": 5.0, "eps": 0.1},
            "vehicles": [{"id": 1, "model": "integrator", "controller": name,
                          "start": [0.5, 8.0], "goals": [[0.0, 0.0]],
                          "params": {"obstacles": [{"center": [0.0, 3.0],
                                                    "axes": [1.5, 1.5]}]}}]}


@dataclass
class Case:
    name: str  # controller name
    scenario: dict[str, Any]
    label: str = ""
    target: bool = False  # a moving target reported at 1 Hz (MPF)
    obstacles: bool = False  # obstacle boxes observed (safety_filter)
    extra: dict[str, Any] = field(default_factory=dict)


def cases() -> list[Case]:
    out = [Case("pf", pf_scenario(), "pf (circle)")]
    for name in ("nominal", "fosm", "fosm-do"):
        out.append(Case(name, mpf_scenario(name), f"{name} (MPF, 2 nb)", target=True))
    out.append(Case("safety_filter", safety_filter_scenario(), "safety_filter (3 obst.)",
                    obstacles=True))
    out.append(Case("clf_cbf", road_scenario(), "clf_cbf (road, 3 lanes, 2 nb)"))
    out.append(Case("cpf", cpf_scenario(), "cpf (7 nb)"))
    for name in ("clf_nominal", "clf_adaptive", "clf_rotating"):
        out.append(Case(name, clf_scenario(name), f"{name} (1 obst.)"))
    return out


# ---------------------------------------------------------------- the closed loop

def _unicycle(pose: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    x, y, phi = pose
    v, w = float(u[0]), float(u[1])
    if abs(w) < 1e-9:
        return np.array([x + v * dt * np.cos(phi), y + v * dt * np.sin(phi), phi])
    phi2 = phi + w * dt
    return np.array([x + v / w * (np.sin(phi2) - np.sin(phi)),
                     y - v / w * (np.cos(phi2) - np.cos(phi)), phi2])


def _target_pose(t: float) -> np.ndarray:
    """Target on a 60 m circle, 0.5 m/s clockwise (mpf_auv)."""
    a = -0.5 * t / 60.0
    return np.array([60.0 * np.cos(a), 60.0 * np.sin(a), a - np.pi / 2])


def _box(center: tuple[float, float], length: float, width: float, heading: float
         ) -> np.ndarray:
    from shoal.geometry.ellipse import box_corners
    return box_corners(np.asarray(center), length, width, heading)


def _output_diff(a: Any, b: Any) -> float:
    """Largest difference between two ControlOutputs (command, gamma rate, values)."""
    d = float(np.max(np.abs(np.asarray(a.u, float) - np.asarray(b.u, float))))
    d = max(d, abs(a.gamma_dot - b.gamma_dot), abs(a.gamma - b.gamma))
    for k, v in a.values.items():
        w = b.values.get(k, np.nan)
        d = max(d, abs(v - w) if np.isfinite(v) or np.isfinite(w) else 0.0)
    if (a.qp is None) != (b.qp is None) or (a.qp is not None and (
            a.qp.status != b.qp.status or a.qp.active != b.qp.active
            or a.qp.active_gamma != b.qp.active_gamma)):
        d = float("inf")
    return d


@dataclass
class Timing:
    ref_us: list[float] = field(default_factory=list)
    new_us: list[float] = field(default_factory=list)
    max_diff: float = 0.0
    statuses: dict[str, int] = field(default_factory=dict)


def closed_loop(case: Case, steps: int, factories: list[Callable[..., Any]],
                timing: Timing | None = None) -> None:
    """Run `steps` control steps of the case's fleet. factories[0] builds the controllers that
    drive the loop; every further factory's controllers get the same observations. With
    `timing`, each step of factories[0] and factories[1] is timed and compared."""
    scen = sc.resolve(copy.deepcopy(case.scenario), case.name)
    dt = 1.0 / float(scen["run"]["control_rate"])
    vehicles = scen["vehicles"]
    fleets = [[f(v, scen, f"vehicles[{i}]") for i, v in enumerate(vehicles)]
              for f in factories]
    poses = {v["id"]: np.array(v["start"], float) for v in vehicles}
    integrator = {v["id"]: v["model"] == "integrator" for v in vehicles}
    u_max = float(scen["world"]["u_max"])
    last: dict[int, Neighbour] = {}
    corners = {101 + k: _box(*ob) for k, ob in enumerate(OBSTACLES)}
    for k in range(steps):
        t = k * dt
        target = None
        if case.target and k % round(1.0 / dt) == 0:
            target = TargetReport(100, t, t, _target_pose(t), k)
        outs = {}
        for i, v in enumerate(vehicles):
            vid = v["id"]
            obs = Observation(t=t, dt=dt, tick=k, pose=poses[vid].copy(), vel=np.zeros(2),
                              neighbours={j: n for j, n in last.items() if j != vid},
                              target=target, new_target=target is not None,
                              obstacles=corners if case.obstacles else {},
                              new_obstacles=case.obstacles and k == 0)
            results = []
            for n_f, fleet in enumerate(fleets):
                o = copy.deepcopy(obs) if n_f else obs
                t0 = time.perf_counter()
                results.append(fleet[i].step(o))
                dt_us = (time.perf_counter() - t0) * 1e6
                if timing is not None and n_f < 2:
                    (timing.ref_us if n_f == 0 else timing.new_us).append(dt_us)
            out = results[0]
            if timing is not None and len(results) > 1:
                timing.max_diff = max(timing.max_diff, _output_diff(out, results[1]))
                st = out.qp.status if out.qp is not None else "-"
                timing.statuses[st] = timing.statuses.get(st, 0) + 1
            outs[vid] = out
        for v in vehicles:
            vid, out = v["id"], outs[v["id"]]
            u = np.asarray(out.u, float)
            last[vid] = Neighbour(vid, t, t, out.gamma, out.gamma_dot, poses[vid].copy(),
                                  u.copy(), dict(out.path_extra))
            if integrator[vid]:
                poses[vid] = poses[vid] + np.r_[np.clip(u[:2], -u_max, u_max) * dt, 0.0]
            else:
                poses[vid] = _unicycle(poses[vid], u, dt)


# ---------------------------------------------------------------- shares (instrumented)

BARRIER = ["cbf:lane_rows", "cbf:vehicle_rows", "cbf:stale_vehicle_rows", "cbf:obstacle_rows"]
QP_SETUP = ["cbf:clf_cbf_qp", "cbf:safety_filter", "cbf:least_violating",
            "cpf:cooperative_rate", "cpf:safe_pf_command", "qp:solve_qp",
            "gqp:solve_generalised_qp"]
PACKAGES = {  # implementation -> where the instrumented functions live
    "new": {"cbf": "shoal.control.cbf", "cpf": "shoal.control.cpf", "qp": "shoal.control.qp",
            "gqp": "shoal.equilibria.generalised_qp"},
    "ref": {"cbf": "reference.cbf", "cpf": "reference.cpf", "qp": "reference.qp",
            "gqp": "shoal.equilibria.generalised_qp"},  # unchanged: no copy kept
    "base": {"cbf": "baseline.shoal.control.cbf", "cpf": "baseline.shoal.control.cpf",
             "qp": "baseline.shoal.control.qp", "gqp": "baseline.shoal.equilibria.generalised_qp"},
}
TREE_PACKAGES = ("shoal", "agents", "simworld", "supervisor", "proto")
BASELINE: dict[str, type] = {}  # controller name -> class of the --baseline tree


def load_baseline(tree: Path) -> dict[str, type]:
    """The controller classes of another source tree: its packages are imported with the tree
    first on sys.path, then moved aside in sys.modules (as baseline.<name>), and the current
    tree's modules are put back."""
    def ours(name: str) -> bool:
        return name.split(".")[0] in TREE_PACKAGES
    if not (tree / "agents" / "controllers").is_dir():
        raise SystemExit(f"--baseline {tree}: not a source tree (no agents/controllers)")
    saved = {k: sys.modules.pop(k) for k in list(sys.modules) if ours(k)}
    sys.path.insert(0, str(tree))
    try:
        table = importlib.import_module("agents.controllers").CONTROLLERS
        classes = {name: _cls(spec) for name, spec in table.items()}
    finally:
        sys.path.remove(str(tree))
        for k in [k for k in sys.modules if ours(k)]:
            sys.modules["baseline." + k] = sys.modules.pop(k)
        sys.modules.update(saved)
    return classes


class _Clock:
    """Exclusive time per category over nested wrapped calls."""

    def __init__(self) -> None:
        self.total: dict[str, float] = {"barrier": 0.0, "qp_setup": 0.0, "qp_solve": 0.0}
        self.stack: list[list[float]] = []  # [start, time of nested wrapped calls]

    def wrap(self, fn: Callable[..., Any], cat: str) -> Callable[..., Any]:
        def timed(*args: Any, **kw: Any) -> Any:
            self.stack.append([time.perf_counter(), 0.0])
            try:
                return fn(*args, **kw)
            finally:
                start, inner = self.stack.pop()
                el = time.perf_counter() - start
                self.total[cat] += el - inner
                if self.stack:
                    self.stack[-1][1] += el
        return timed


class _SolverProxy:
    def __init__(self, clock: _Clock, solver: Any) -> None:
        object.__setattr__(self, "_s", solver)
        object.__setattr__(self, "solve", clock.wrap(solver.solve, "qp_solve"))

    def __getattr__(self, name: str) -> Any:
        return getattr(self._s, name)

    def __setattr__(self, name: str, value: Any) -> None:
        setattr(self._s, name, value)


def shares(case: Case, steps: int, impl: str) -> dict[str, float]:
    """Share of the step time per category, `impl` "ref", "base" or "new" (fresh
    controllers)."""
    import piqp

    clock = _Clock()
    patched: list[tuple[Any, str, Any]] = []

    def patch(obj: Any, name: str, new: Any) -> None:
        patched.append((obj, name, getattr(obj, name)))
        setattr(obj, name, new)

    pkg = PACKAGES[impl]
    originals = {s: getattr(importlib.import_module(pkg[s.split(":")[0]]), s.split(":")[1])
                 for s in BARRIER + QP_SETUP}
    wrapped = {s: clock.wrap(fn, "barrier" if s in BARRIER else "qp_setup")
               for s, fn in originals.items()}
    # replace every module-level reference to a wrapped function (controllers import names)
    for mod in list(sys.modules.values()):
        name = getattr(mod, "__name__", "")
        if not name.startswith(("shoal.", "agents.", "reference.", "baseline.")):
            continue
        for attr, val in list(vars(mod).items()):
            for s, fn in originals.items():
                if val is fn:
                    patch(mod, attr, wrapped[s])
    dense = piqp.DenseSolver
    patch(piqp, "DenseSolver", lambda: _SolverProxy(clock, dense()))
    reset = getattr(importlib.import_module(pkg["qp"]), "reset_workspaces", None)
    if reset is not None:
        reset()  # reused solvers are created again, through the proxy
    total = [0.0]
    ctrl = BASELINE[case.name] if impl == "base" else _cls(
        (CONTROLLERS if impl == "new" else REFERENCE)[case.name])

    def factory(v: dict, s: dict, key: str) -> Any:
        c = ctrl(v, s, key)
        step = c.step

        def timed(obs: Observation) -> Any:
            t0 = time.perf_counter()
            try:
                return step(obs)
            finally:
                total[0] += time.perf_counter() - t0
        c.step = timed
        return c
    try:
        closed_loop(case, steps, [factory])
    finally:
        for obj, name, old in reversed(patched):
            setattr(obj, name, old)
        if reset is not None:
            reset()
    t = total[0]
    out = {k: v / t for k, v in clock.total.items()} if t > 0 else {}
    out["other"] = 1.0 - sum(out.values())
    return out


# ---------------------------------------------------------------- main

def _pct(x: list[float], q: float) -> float:
    return float(np.percentile(x, q)) if x else float("nan")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=1500,
                    help="timed control steps per controller (summed over its vehicles)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "controllers.json"))
    ap.add_argument("--only", nargs="*", default=None, help="controller names to run")
    ap.add_argument("--baseline", default=None,
                    help="source tree whose controllers replace the reference (old vs new)")
    args = ap.parse_args(argv)
    if args.baseline:
        BASELINE.update(load_baseline(Path(args.baseline).resolve()))
    old = "base" if args.baseline else "ref"
    print("reference columns:", f"baseline {args.baseline}" if args.baseline else "tests/reference")
    load = os.getloadavg()
    print(f"load average (1/5/15 min): {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    rows = []
    for case in cases():
        if args.only and case.name not in args.only:
            continue
        n_veh = len(case.scenario["vehicles"])
        steps = max(1, -(-args.samples // n_veh))
        timing = Timing()
        old_cls = BASELINE[case.name] if args.baseline else _cls(REFERENCE[case.name])
        closed_loop(case, steps, [old_cls, _cls(CONTROLLERS[case.name])], timing)
        share = {impl: shares(case, min(steps, 400), x)
                 for impl, x in (("ref", old), ("new", "new"))}
        row = {"controller": case.name, "case": case.label, "samples": len(timing.new_us),
               "ref_p50_us": _pct(timing.ref_us, 50), "ref_p99_us": _pct(timing.ref_us, 99),
               "new_p50_us": _pct(timing.new_us, 50), "new_p99_us": _pct(timing.new_us, 99),
               "ref_mean_us": float(np.mean(timing.ref_us)),
               "new_mean_us": float(np.mean(timing.new_us)),
               "max_output_diff": timing.max_diff, "statuses": timing.statuses,
               "shares": share}
        row["speedup_p50"] = row["ref_p50_us"] / row["new_p50_us"]
        rows.append(row)
        _print_row(row, header=len(rows) == 1)
    load_end = os.getloadavg()
    print(f"load average at the end: {load_end[0]:.2f} {load_end[1]:.2f} {load_end[2]:.2f}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"load_start": load, "load_end": load_end,
                               "reference": args.baseline or "tests/reference", "rows": rows},
                              indent=2))
    print(f"written {out}")


def _print_row(r: dict[str, Any], header: bool) -> None:
    if header:
        print(f"{'controller':32s} {'ref p50':>9s} {'ref p99':>9s} {'new p50':>9s} "
              f"{'new p99':>9s} {'x p50':>6s}  {'ref: bar/set/solve/rest':>19s}  "
              f"{'new: bar/set/solve/rest':>19s}  {'max |diff|':>10s}")
    sh = [f"{s.get('barrier', 0):4.0%}/{s.get('qp_setup', 0):4.0%}/{s.get('qp_solve', 0):4.0%}"
          f"/{s.get('other', 0):4.0%}" for s in (r["shares"]["ref"], r["shares"]["new"])]
    print(f"{r['case']:32s} {r['ref_p50_us']:9.1f} {r['ref_p99_us']:9.1f} {r['new_p50_us']:9.1f} "
          f"{r['new_p99_us']:9.1f} {r['speedup_p50']:6.1f}  {sh[0]:>19s}  {sh[1]:>19s}  "
          f"{r['max_output_diff']:10.2e}", flush=True)


if __name__ == "__main__":
    main()
