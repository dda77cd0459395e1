"""Headless MAVProxy for the ground-station tests (a real client, installed by ./dev)."""

from __future__ import annotations

import subprocess
import sys
import threading
from pathlib import Path

MAVPROXY = Path(sys.executable).parent / "mavproxy.py"
INSTALL = "pip install pymavlink pyserial && pip install --no-deps MAVProxy"


def start_mavproxy(workdir: Path, master_port: int, out_port: int
                   ) -> tuple[subprocess.Popen, list[str]]:
    """MAVProxy listening for the bridge on master_port, forwarding to out_port; its stdout
    lines are collected into the returned list as they come."""
    proc = subprocess.Popen(
        [sys.executable, str(MAVPROXY), f"--master=udpin:127.0.0.1:{master_port}",
         f"--out=udpout:127.0.0.1:{out_port}", "--daemon", "--non-interactive",
         f"--state-basedir={workdir}", f"--logfile={workdir / 'mav.tlog'}"],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        cwd=workdir, start_new_session=True)
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")),
                     daemon=True).start()
    return proc, lines
