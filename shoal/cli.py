"""`shoal` command line. Each subcommand lives in shoal/commands/<name>.py with
`register(subparsers)` that adds its parser and sets `func(args) -> int`."""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys

from shoal.errors import ShoalError

DESCRIPTION = """Run, fault-inject and measure a fleet of marine robots as a distributed program:
one OS process per vehicle (observers and QP controllers), a world, a supervisor and a recorder
talking over Eclipse Zenoh. Start with `shoal run` (the default scenario) and see README.md."""

COMMANDS = (
    "run", "world", "agent", "supervisor", "recorder", "router", "bridge",
    "analyze", "simulate", "compare", "plot", "report", "faults", "recover", "summary",
)

LAUNCHERS = ("run", "faults")  # commands that start fleet processes


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


PROCESSES = ("world", "agent", "supervisor", "recorder", "router")  # fleet processes


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """Every command's parser, or only `only`'s: a fleet process does not import the other
    commands' modules (the equilibria analysis, the launcher: 0.5 s and 40 MB per process)."""
    parser = argparse.ArgumentParser(prog="shoal", description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"shoal {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS if only is None else (only,):
        try:
            module = importlib.import_module(f"shoal.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"shoal.commands.{name}":
                continue  # command not built yet
            raise
        module.register(sub)
    return parser


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("shoal")
    except PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown (not installed)"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser(argv[0] if argv and argv[0] in PROCESSES else None)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    if args.command in LAUNCHERS:  # SIGTERM stops a launcher like Ctrl-C: no orphans
        signal.signal(signal.SIGTERM, _interrupt)
        # and so does SIGINT, even when the shell started us with it ignored (a background job)
        signal.signal(signal.SIGINT, _interrupt)
    try:
        return int(args.func(args) or 0)
    except ShoalError as exc:
        print(f"shoal {args.command}: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"shoal {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into e.g. `head`: not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
