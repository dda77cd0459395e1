"""Shared plumbing of the process subcommands (world, agent, supervisor, recorder)."""

from __future__ import annotations

import argparse
import os
import sys
import traceback
from collections.abc import Callable

from shoal.errors import ShoalError
from shoal.runtime.node import Node, add_node_arguments


def node_parser(sub: argparse._SubParsersAction, name: str,
                help_text: str) -> argparse.ArgumentParser:
    parser = sub.add_parser(name, help=help_text, description=help_text)
    add_node_arguments(parser)
    return parser


def run_node(role: str, ident: int, args: argparse.Namespace,
             body: Callable[[Node], int]) -> int:
    """Open the node, run `body`, always close the session. Unexpected errors print one
    line (and the traceback to the process log, for the developer) and exit 1."""
    try:
        node = Node(role, ident, args)
    except ShoalError:
        raise
    except Exception as exc:  # zenoh open failures and the like
        print(f"{role}: cannot start: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
        return 1
    code = 1
    try:
        code = body(node)
    except Exception as exc:
        traceback.print_exc(file=sys.stderr)
        print(f"{role}: failed: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
        code = 1
    finally:
        try:
            node.close()
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)  # zenoh's threads can hold interpreter shutdown; outputs are written
    return code
