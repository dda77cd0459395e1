"""Running real fleets from tests: `shoal run` as a subprocess, results read back from RUN_DIR."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "scenarios"


@dataclass
class FleetRun:
    proc: subprocess.CompletedProcess
    run_dir: Path

    @property
    def summary(self) -> dict[str, Any]:
        return json.loads((self.run_dir / "summary.json").read_text())


def shoal_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "shoal", *args]


STARTED: list[tuple[subprocess.Popen, Path]] = []  # every fleet a test started (conftest reaps)


def run_fleet(out: Path, *args: str, timeout: float = 600) -> FleetRun:
    """`shoal run ARGS --out OUT --quiet`; returns the finished process and its run dir. On a
    timeout the fleet is stopped (`reap`) before the error propagates."""
    proc = start_fleet(out, *args)
    try:
        stdout, stderr = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        reap(proc, out)
        raise
    return FleetRun(subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr), out)


def start_fleet(out: Path, *args: str, sigint_ignored: bool = False) -> subprocess.Popen:
    """`shoal run` in the background; `sigint_ignored`: started the way a shell starts a
    background job (SIGINT ignored), which `shoal run` must override."""
    pre = (lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)) if sigint_ignored else None
    proc = subprocess.Popen(shoal_cmd("run", *args, "--out", str(out), "--quiet"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            preexec_fn=pre)
    STARTED.append((proc, out))
    return proc


def reap(proc: subprocess.Popen, out: Path, grace: float = 30.0) -> list[int]:
    """Stop a fleet a test started and leave nothing behind: SIGTERM to `shoal run` (it stops
    its processes), SIGKILL after `grace`, then SIGKILL any process still holding `out` in its
    command line (each fleet process runs in its own session, outside the launcher's group).
    Returns the pids killed that way (orphans)."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.communicate(timeout=grace)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
    orphans = []
    needle = str(out).encode()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        if needle in cmdline and b"shoal" in cmdline:
            try:
                os.kill(int(entry.name), signal.SIGKILL)
                orphans.append(int(entry.name))
            except ProcessLookupError:
                pass
    return orphans


def wait_for(predicate: Any, what: str, timeout: float = 60.0, poll: float = 0.05) -> Any:
    """Poll `predicate` until it returns a truthy value (a condition with a deadline)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(poll)
    raise AssertionError(f"timed out waiting for {what}")


def run_info(run_dir: Path, timeout: float = 60.0) -> dict[str, Any]:
    """RUN_DIR/run.json (run id and Zenoh endpoint), once the launcher has written it."""
    path = run_dir / "run.json"

    def read() -> dict[str, Any] | None:
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError):
            return None

    return wait_for(read, f"{path}", timeout)


def fleet_session(info: dict[str, Any], vehicle_ids: list[int], timeout: float = 60.0) -> Any:
    """A ZenohBus on the run's endpoint that has seen the liveliness token of the world, the
    supervisor and every agent: tokens come after a process's subscriptions, so from then on
    what it publishes reaches all of them."""
    import threading

    from shoal.runtime.transport import ZenohBus, ZenohOptions

    mode = "client" if info.get("mode") == "client" else "peer"
    bus = ZenohBus(ZenohOptions(mode=mode, connect=[info["endpoint"]]))
    seen: set[str] = set()
    lock = threading.Lock()

    def on_alive(key: str, up: bool) -> None:
        with lock:
            (seen.add if up else seen.discard)("/".join(key.split("/")[-2:]))

    bus.watch_alive(f"shoal/{info['run_id']}/alive/**", on_alive)
    need = {"world/0", "supervisor/0"} | {f"agent/{v}" for v in vehicle_ids}
    wait_for(lambda: need <= seen, f"liveliness of {sorted(need)}", timeout)
    return bus


def stop_fleet(bus: Any, run_id: str, proc: subprocess.Popen, source: str = "test",
               timeout: float = 120) -> str:
    """Ask a running fleet to stop (FleetControl on the run's control key), wait for `shoal run`
    to end, then close `bus`; returns its stderr. The session stays open until the end:
    closing it right after the put can discard the queued stop."""
    from proto import FleetControl, Keys, encode

    bus.publish(Keys(run_id).control, encode(FleetControl(action="stop", source=source)))
    try:
        _, stderr = proc.communicate(timeout=timeout)
    finally:
        bus.close()
    return stderr or ""


def fifo_allowed() -> bool:
    """Whether this machine lets a process use SCHED_FIFO (asked in a child, so that the test
    process keeps its own scheduler)."""
    code = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))"
    return subprocess.run([sys.executable, "-c", code], capture_output=True).returncode == 0
