"""`shoal recover RUN_DIR`: rebuild a readable RUN_DIR/run.mcap after a recorder crash."""

from __future__ import annotations

import argparse
from pathlib import Path

from shoal.recorder.recover import recover


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("recover", help="make a readable run.mcap from a crashed recording",
                       description="Merge RUN_DIR/run.mcap and the restarted recorder's "
                                   "run.<n>.mcap segments, each read up to its last complete "
                                   "chunk, into one finished run.mcap (originals kept in "
                                   "RUN_DIR/segments/).")
    p.add_argument("run_dir", type=Path, help="the run directory")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    report = recover(args.run_dir)
    for s in report["segments"]:
        state = "complete" if s["complete"] else "cut off (read to its last complete chunk)"
        print(f"  {s['file']}: {s['messages']} messages, {state}")
    print(f"{args.run_dir / 'run.mcap'}: {report['messages']} messages")
    return 0
