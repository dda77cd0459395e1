"""`shoal plot RUN_DIR`: thesis-style figures of a run (PNG) from its recording."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("plot", help="write a run's figures as PNG", description=__doc__)
    p.add_argument("run_dir", type=Path, help="run directory (holds run.mcap)")
    p.add_argument("--out", type=Path, default=None,
                   help="output directory (default RUN_DIR/plots)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from shoal.results.plots import write_plots
    from shoal.results.recording import load_recording, load_scenario

    rec = load_recording(args.run_dir)
    files = write_plots(rec, load_scenario(args.run_dir), args.out or args.run_dir / "plots")
    for f in files:
        print(f)
    return 0
