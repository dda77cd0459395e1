"""`shoal bridge mavlink`: a run's vehicles and targets as MAVLink systems.
`shoal bridge foxglove`: a running fleet live in Foxglove (WebSocket)."""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from shoal.errors import ShoalError
from shoal.runtime.transport import add_zenoh_arguments, options_from_args

DEFAULT_RATE = 5.0
DEFAULT_MAVLINK_OUT = "udpout:127.0.0.1:14550"  # where QGroundControl and MAVProxy listen
DEFAULT_FOXGLOVE_PORT = 8765


def bridge_argv(out_url: str, rate: float | None = None, origin: str | None = None) -> list[str]:
    """The `shoal` arguments that start a MAVLink bridge sending to `out_url`, without the
    common process arguments (--run, --scenario, --run-dir, zenoh) the launcher appends."""
    argv = ["bridge", "mavlink", "--out", out_url]
    if rate is not None:
        argv += ["--rate", repr(float(rate))]
    if origin is not None:
        argv += ["--origin", origin]
    return argv


def foxglove_argv(port: int, origin: str | None = None) -> list[str]:
    """The `shoal` arguments that start the live Foxglove bridge on `port` (the launcher
    appends the common process arguments)."""
    argv = ["bridge", "foxglove", "--port", str(int(port))]
    if origin is not None:
        argv += ["--origin", origin]
    return argv


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("bridge", help="bridge a run to a ground station or Foxglove",
                                   description=__doc__)
    kinds = parser.add_subparsers(dest="bridge_kind", metavar="KIND", required=True)
    p = kinds.add_parser(
        "mavlink", help="MAVLink telemetry, parameters, missions and pause/resume",
        description="Every vehicle and target of a running fleet as its own MAVLink system: "
                    "HEARTBEAT and HOME_POSITION at 1 Hz; positions, attitude, GPS_RAW_INT and "
                    "VFR_HUD at --rate; read-only parameters, the vehicle's path as its mission; "
                    "pause/resume with MAV_CMD_DO_PAUSE_CONTINUE. Attach with --run-dir RUN_DIR "
                    "(reads RUN_DIR/run.json).")
    p.add_argument("--run-dir", default=None, type=Path,
                   help="directory of the running fleet (shoal run --out, or the path it "
                        "printed)")
    p.add_argument("--out", default=DEFAULT_MAVLINK_OUT, metavar="URL",
                   help="pymavlink connection string of the ground station "
                        f"(default {DEFAULT_MAVLINK_OUT})")
    p.add_argument("--rate", type=float, default=DEFAULT_RATE,
                   help=f"telemetry rate per system, Hz (default {DEFAULT_RATE:g})")
    p.add_argument("--origin", default=None, metavar="LAT,LON[,ALT]",
                   help="geodetic origin of the local frame (default: the scenario's "
                        "world.origin)")
    p.add_argument("--targets-as-traffic", action="store_true",
                   help="send the targets as AIS_VESSEL traffic (from the first vehicle) "
                        "instead of as MAVLink systems")
    p.add_argument("--run", default=None, help="run id (instead of --run-dir's run.json)")
    p.add_argument("--scenario", default=None, help="resolved scenario file (with --run)")
    add_zenoh_arguments(p)
    p.set_defaults(func=_exiting(run_mavlink))

    f = kinds.add_parser(
        "foxglove", help="watch a running fleet live in Foxglove (WebSocket)",
        description="Serve a running fleet over the Foxglove WebSocket protocol: the channels "
                    "of the recording, in sim time; pause/resume from the app. Attach with "
                    "--run-dir RUN_DIR (reads RUN_DIR/run.json), then open "
                    "ws://127.0.0.1:PORT in Foxglove.")
    f.add_argument("--run-dir", default=None, type=Path,
                   help="directory of the running fleet (shoal run --out, or the path it "
                        "printed)")
    f.add_argument("--port", type=int, default=DEFAULT_FOXGLOVE_PORT,
                   help=f"WebSocket port (default {DEFAULT_FOXGLOVE_PORT}; 0: any free port)")
    f.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1; 0.0.0.0 for other hosts)")
    f.add_argument("--origin", default=None, metavar="LAT,LON[,ALT]",
                   help="geodetic origin of the fixes (default: the scenario's world.origin)")
    f.add_argument("--run", default=None, help="run id (instead of --run-dir's run.json)")
    f.add_argument("--scenario", default=None, help="resolved scenario file (with --run)")
    add_zenoh_arguments(f)
    f.set_defaults(func=_exiting(run_foxglove))


def _mavlink_endpoint(args: argparse.Namespace) -> tuple[str, str, object]:
    """(run id, scenario file, Zenoh options) from --run/--scenario (the launcher's way) or
    from --run-dir's run.json (attaching to a running fleet)."""
    from shoal.runtime.attach import attach

    if args.run is not None:
        if args.scenario is None:
            raise ShoalError("--run needs --scenario")
        return args.run, args.scenario, options_from_args(args)
    if args.run_dir is not None:
        found = attach(args.run_dir, "bridge")
        return found.run_id, found.scenario, found.options
    raise ShoalError("give --run-dir RUN_DIR of a running fleet (or --run and --scenario)")


def run_mavlink(args: argparse.Namespace) -> int:
    from shoal import scenario as scenario_mod
    from shoal.mavlink.bridge import MavlinkBridge
    from shoal.mavlink.geo import origin_of
    from shoal.mavlink.systems import systems_from_scenario

    if not args.rate > 0:
        raise ShoalError(f"--rate {args.rate:g}: must be positive")
    run_id, scenario_file, opts = _mavlink_endpoint(args)
    scenario = scenario_mod.load(scenario_file, features=False)
    origin = origin_of(scenario, args.origin)
    systems = systems_from_scenario(scenario)
    bridge_bus, stop = _open(opts)
    try:
        bridge = MavlinkBridge(bridge_bus, run_id, systems, args.out, origin, args.rate,
                               scenario=scenario, targets_as_traffic=args.targets_as_traffic)
    except OSError as exc:
        bridge_bus.close()
        raise ShoalError(f"--out {args.out}: {exc}") from None
    print(f"shoal bridge mavlink: run {run_id}, {len(bridge.systems)} systems to {args.out}",
          flush=True)
    return _serve(bridge, bridge_bus, stop)


def _open(opts: Any) -> tuple[Any, threading.Event]:
    """A bridge's Zenoh session (only its FleetControl puts block) and the stop flag that
    SIGTERM and SIGINT set."""
    from shoal.runtime.transport import ZenohBus

    try:
        bus = ZenohBus(opts, block=lambda key: key.endswith("/control"))
    except Exception as exc:  # zenoh raises its own ZError on bad endpoints
        raise ShoalError(f"cannot open the Zenoh session: {exc}") from None
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    return bus, stop


def _serve(bridge: Any, bus: Any, stop: threading.Event) -> int:
    """Run a bridge until `stop`; its session and the bus are closed whatever happens."""
    try:
        bridge.start()
        bridge.run(stop)
    finally:
        bridge.close()
        bus.close()
    return 0


def _exiting(run: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    """Run a bridge, then leave at once (os._exit) once its sessions are closed: Zenoh's threads
    can hold the interpreter's shutdown, and a SIGTERM during that shutdown (the launcher
    stopping it) finds no Python handler left and kills it (exit -15, a failed run)."""
    def wrapped(args: argparse.Namespace) -> int:
        code = run(args)
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return wrapped


def run_foxglove(args: argparse.Namespace) -> int:
    from shoal import scenario as scenario_mod
    from shoal.foxglove.live import LiveFoxglove
    from shoal.mavlink.geo import origin_of
    from shoal.runtime.attach import attach

    if not 0 <= args.port <= 65535:
        raise ShoalError(f"--port {args.port}: expected 0-65535")
    if args.run is not None:  # started by `shoal run --foxglove`: everything on the line
        if args.scenario is None:
            raise ShoalError("--run needs --scenario")
        run_id, scenario_file, opts = args.run, args.scenario, options_from_args(args)
    elif args.run_dir is not None:
        found = attach(args.run_dir, "foxglove")
        run_id, scenario_file, opts = found.run_id, found.scenario, found.options
    else:
        raise ShoalError("give --run-dir RUN_DIR of a running fleet (or --run and --scenario)")
    scenario = scenario_mod.load(scenario_file, features=False)
    origin = origin_of(scenario, args.origin)
    bus, stop = _open(opts)
    try:
        bridge = LiveFoxglove(bus, run_id, scenario, origin, args.port, args.host)
    except Exception as exc:  # the SDK raises its own error on a port in use
        bus.close()
        raise ShoalError(f"--port {args.port}: cannot serve: {exc}") from None
    print(f"shoal bridge foxglove: run {run_id} on ws://{args.host}:{bridge.port}",
          flush=True)
    return _serve(bridge, bus, stop)
