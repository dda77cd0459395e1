"""Headless MAVProxy for the ground-station tests (a real client, installed by ./dev)."""

from __future__ import annotations

import subprocess
import sys
import threading
from pathlib import Path

MAVPROXY = Path(sys.executable).parent / "mavproxy.py"
INSTALL = "pip install pymavlink pyserial && pip install --no-deps MAVProxy"


def start_mavproxy(workdir: Path, master_port: int, out_port: int | None = None,
                   interactive: bool = False) -> tuple[subprocess.Popen, list[str]]:
    """MAVProxy listening for the bridge on master_port, forwarding to out_port (if given); its
    stdout lines are collected into the returned list as they come. `interactive`: it reads
    its commands from the process' stdin (a pipe: `proc.stdin.write("vehicle 2\\n")`), as a
    user at its prompt would type them."""
    argv = [sys.executable, str(MAVPROXY), f"--master=udpin:127.0.0.1:{master_port}",
            f"--state-basedir={workdir}", f"--logfile={workdir / 'mav.tlog'}"]
    if out_port is not None:
        argv.append(f"--out=udpout:127.0.0.1:{out_port}")
    if not interactive:
        argv += ["--daemon", "--non-interactive"]
    proc = subprocess.Popen(
        argv, stdin=subprocess.PIPE if interactive else subprocess.DEVNULL,
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=workdir,
        start_new_session=True)
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")),
                     daemon=True).start()
    return proc, lines
