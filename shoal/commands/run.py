"""`shoal run [SCENARIO]`: run a scenario through the whole multi-process fleet."""

from __future__ import annotations

import argparse
from pathlib import Path

from shoal.commands.bridge import DEFAULT_FOXGLOVE_PORT
from shoal.errors import ShoalError
from shoal.fleet.launcher import DEFAULT_SCENARIO, Launcher, RunOptions, print_summary


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run a scenario through the multi-process fleet",
                       description="Run a scenario: world, supervisor, recorder and one process "
                                   "per vehicle over Zenoh. Writes RUN_DIR/run.mcap, "
                                   "summary.json and scenario.toml.")
    p.add_argument("scenario", nargs="?", type=Path, default=DEFAULT_SCENARIO,
                   help="scenario TOML, or the name of a shipped one such as cpf_star "
                        "(default: the shipped default.toml)")
    p.add_argument("--duration", type=float, help="sim seconds (overrides run.duration)")
    p.add_argument("--seed", type=int, help="random seed (overrides run.seed)")
    p.add_argument("--mode", choices=("lockstep", "realtime"), help="clock mode")
    p.add_argument("--out", type=Path, help="RUN_DIR (default runs/<scenario>-<timestamp>/)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key, e.g. world.current=[0,0] (repeatable)")
    p.add_argument("--router", action="store_true",
                   help="start a Zenoh router and connect every process to it as a client")
    p.add_argument("--routers", type=int, default=None, choices=(1, 2), metavar="N",
                   help="router topology with N routers (1 or 2): with 2, the second half of "
                        "the vehicles are clients of router-2, connected to the first "
                        "(docs/deployment.md); implies --router")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="extra Zenoh endpoint every process connects to (multi-host)")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="extra Zenoh endpoint to listen on")
    p.add_argument("--mavlink", metavar="URL", help="start the MAVLink bridge, e.g. "
                                                    "udpout:127.0.0.1:14550")
    p.add_argument("--targets-as-traffic", action="store_true",
                   help="with --mavlink: send the targets as AIS_VESSEL traffic (from the first "
                        "vehicle) instead of as MAVLink systems of their own")
    p.add_argument("--foxglove", nargs="?", type=int, const=DEFAULT_FOXGLOVE_PORT,
                   default=None, metavar="PORT",
                   help="serve the fleet live to Foxglove on ws://127.0.0.1:PORT (default "
                        f"{DEFAULT_FOXGLOVE_PORT}); use with --mode realtime to watch")
    p.add_argument("--origin", metavar="LAT,LON[,ALT]",
                   help="geodetic origin of the local frame for the recording and the bridges "
                        "(overrides world.origin)")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument("--fault", dest="faults", action="append", default=[], metavar="TABLE",
                   help='inject a fault, an inline [[faults]] table, e.g. '
                        '\'kind="kill", process="agent-2", at=30\' (repeatable; docs/faults.md)')
    p.add_argument("--credentials", type=Path, metavar="FILE",
                   help="user:password lines for the router topology (default: generated "
                        "per run into RUN_DIR/credentials/)")
    p.add_argument("--no-auth", dest="auth", action="store_false",
                   help="router topology without authentication and access control")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    if args.targets_as_traffic and not args.mavlink:
        raise ShoalError("--targets-as-traffic needs --mavlink URL (it is the MAVLink bridge's)")
    opts = RunOptions(scenario=args.scenario, sets=args.sets, duration=args.duration,
                      seed=args.seed, mode=args.mode, out=args.out,
                      router=args.router or args.routers is not None, routers=args.routers or 1,
                      connect=args.connect, listen=args.listen, mavlink=args.mavlink,
                      foxglove=args.foxglove, origin=args.origin, quiet=args.quiet,
                      targets_as_traffic=args.targets_as_traffic,
                      faults=args.faults, auth=args.auth, credentials=args.credentials)
    launcher = Launcher(opts)
    code = launcher.run()
    if code == 0:
        print_summary(launcher.summary, launcher.run_dir)
    return code
