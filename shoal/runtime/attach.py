"""Attaching a tool to a running fleet from what `shoal run` wrote in RUN_DIR.

RUN_DIR/run.json (written once the first process listens): run id, the Zenoh endpoint, the
session mode (peer, or client of the run's router) and whether the router authenticates;
RUN_DIR/scenario.toml: the resolved scenario; RUN_DIR/credentials/<user>.password: the
password of a user of an authenticated run (docs/operations.md).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from shoal.errors import ShoalError
from shoal.runtime.transport import ZenohOptions, password_for


@dataclass(frozen=True)
class RunEndpoint:
    run_id: str
    scenario: Path
    options: ZenohOptions


def attach(run_dir: Path, user: str) -> RunEndpoint:
    """The run id, scenario file and Zenoh options of the fleet running in `run_dir`; in an
    authenticated run, as `user`."""
    info_path = Path(run_dir) / "run.json"
    try:
        info = json.loads(info_path.read_text())
        run_id, endpoint = str(info["run_id"]), str(info["endpoint"])
    except FileNotFoundError:
        raise ShoalError(f"{info_path}: no such file (is a fleet running in {run_dir}? "
                         "`shoal run` writes it once the fleet listens)") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ShoalError(f"{info_path}: cannot read the run's endpoint: {exc}") from None
    scenario = Path(run_dir) / "scenario.toml"
    if not scenario.exists():
        raise ShoalError(f"{scenario}: no such file")
    mode = "client" if info.get("mode") == "client" else "peer"
    opts = ZenohOptions(mode=mode, connect=[endpoint])
    if info.get("auth"):
        pw_file = Path(run_dir) / "credentials" / f"{user}.password"
        try:
            password = password_for(pw_file.read_text(), user)
        except (OSError, ValueError):
            raise ShoalError(f"{pw_file}: this run authenticates every session and has no "
                             f"'{user}' credentials; start it with the bridge "
                             "(shoal run --foxglove / --mavlink) or with --no-auth") from None
        opts = ZenohOptions(mode=mode, connect=[endpoint], user=user, password=password)
    return RunEndpoint(run_id, scenario, opts)
