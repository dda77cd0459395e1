"""`shoal recorder`: writes RUN_DIR/run.mcap from everything under shoal/<run>/**."""

from __future__ import annotations

import argparse

from shoal.commands._node import node_parser, run_node


def register(sub: argparse._SubParsersAction) -> None:
    p = node_parser(sub, "recorder", "record the run to RUN_DIR/run.mcap")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from shoal.recorder.process import main

    return run_node("recorder", 0, args, main)
