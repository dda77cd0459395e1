"""`shoal bridge mavlink`: a run's vehicles and targets as MAVLink systems."""

from __future__ import annotations

import argparse
import signal
import threading

from shoal.errors import ShoalError
from shoal.transport import add_zenoh_arguments, options_from_args

DEFAULT_RATE = 5.0


def bridge_argv(out_url: str, rate: float | None = None, origin: str | None = None) -> list[str]:
    """The `shoal` arguments that start a MAVLink bridge sending to `out_url`, without the
    common process arguments (--run, --scenario, --run-dir, zenoh) the launcher appends."""
    argv = ["bridge", "mavlink", "--out", out_url]
    if rate is not None:
        argv += ["--rate", repr(float(rate))]
    if origin is not None:
        argv += ["--origin", origin]
    return argv


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("bridge", help="bridge a run to a ground station",
                                   description=__doc__)
    kinds = parser.add_subparsers(dest="bridge_kind", metavar="KIND", required=True)
    p = kinds.add_parser("mavlink", help="MAVLink telemetry and pause/resume commands",
                         description="Every vehicle and target as its own MAVLink system "
                                     "(HEARTBEAT 1 Hz, positions, attitude at --rate).")
    p.add_argument("--out", required=True, metavar="URL",
                   help="pymavlink connection string, e.g. udpout:127.0.0.1:14550")
    p.add_argument("--rate", type=float, default=DEFAULT_RATE,
                   help=f"telemetry rate per system, Hz (default {DEFAULT_RATE:g})")
    p.add_argument("--origin", default=None, metavar="LAT,LON",
                   help="geodetic origin of the local frame (default 41.185,-8.704, Leixoes)")
    p.add_argument("--run", required=True, help="run id")
    p.add_argument("--scenario", required=True, help="resolved scenario file")
    p.add_argument("--run-dir", default=None, help="run directory (unused by the bridge)")
    add_zenoh_arguments(p)
    p.set_defaults(func=run_mavlink)


def run_mavlink(args: argparse.Namespace) -> int:
    from shoal import scenario as scenario_mod
    from shoal.mavlink.bridge import MavlinkBridge
    from shoal.mavlink.geo import DEFAULT_ORIGIN, parse_origin
    from shoal.mavlink.systems import systems_from_scenario
    from shoal.transport import ZenohBus

    if not args.rate > 0:
        raise ShoalError(f"--rate {args.rate:g}: must be positive")
    origin = parse_origin(args.origin) if args.origin else DEFAULT_ORIGIN
    systems = systems_from_scenario(scenario_mod.load(args.scenario, features=False))
    try:
        bridge_bus = ZenohBus(options_from_args(args), block=lambda key: key.endswith("/control"))
    except Exception as exc:  # zenoh raises its own ZError on bad endpoints
        raise ShoalError(f"cannot open the Zenoh session: {exc}") from None
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    try:
        bridge = MavlinkBridge(bridge_bus, args.run, systems, args.out, origin, args.rate)
    except OSError as exc:
        bridge_bus.close()
        raise ShoalError(f"--out {args.out}: {exc}") from None
    try:
        bridge.start()
        bridge.run(stop)
    finally:
        bridge.close()
        bridge_bus.close()
    return 0
