"""`shoal summary RUN_DIR`: write RUN_DIR/summary.json from what a fleet's processes left there.

`shoal run` writes the summary itself; this is for a fleet started some other way (compose.yaml's
`summary` service, processes started by hand). Every process writes its counters (stats/) and
series (series/) when it ends, so the summary is built once the world and the agents have
ended. What only a launcher knows is left out: `processes` is [] (their exit codes) and
`wall_time_s` null (docs/deployment.md). Processes still running (under compose: the recorder,
the supervisor and the bridges, stopped after the summary) are missing from the counters.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("summary", help="write RUN_DIR/summary.json from a finished run's files",
                       description=__doc__.split("\n\n")[1],
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", type=Path, help="the run directory (the processes' --run-dir)")
    p.add_argument("--scenario", default=None,
                   help="the scenario the fleet ran (default RUN_DIR/scenario.toml)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from shoal import scenario as scenario_mod
    from shoal.errors import ShoalError
    from shoal.results.summary import RunData, write_summary

    run_dir: Path = args.run_dir
    if not (run_dir / "stats").is_dir():
        raise ShoalError(f"{run_dir}: no stats/ folder: not a run directory, or no process of "
                         "the run has ended yet")
    scenario = scenario_mod.load(args.scenario or run_dir / "scenario.toml", features=False)
    summary = write_summary(RunData.load(run_dir, scenario, [], None))
    print(f"scenario {summary['scenario']}: {summary['sim_time_s']:.1f} s simulated")
    for v in summary["vehicles"]:
        if v["path_error_steady_mean"] is not None:
            print(f"  vehicle {v['id']}: path error steady mean {v['path_error_steady_mean']:.3f}"
                  f" m, final {v['path_error_final']:.3f} m")
    print(f"summary: {run_dir / 'summary.json'}")
    return 0
