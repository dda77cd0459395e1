"""The command line a new user meets: a version, a description, and help for every command
that prints without format debris."""

import subprocess
import sys

import pytest

from shoal.cli import COMMANDS


def shoal(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "shoal", *args], capture_output=True,
                          text=True, timeout=60)


def test_version_and_description():
    out = shoal("--version")
    assert out.returncode == 0 and out.stdout.startswith("shoal ")
    top = shoal("--help")
    assert top.returncode == 0 and "marine robots" in top.stdout


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_has_help_without_format_debris(command):
    out = shoal(command, "--help")
    assert out.returncode == 0, out.stderr
    assert "usage: shoal" in out.stdout and "%%" not in out.stdout


def test_progress_goes_to_stderr_with_percent_and_time_left(tmp_path):
    out = subprocess.run([sys.executable, "-m", "shoal", "run", "--duration", "20", "--out",
                          str(tmp_path / "run")], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    lines = [ln for ln in out.stderr.splitlines() if ln.startswith("sim ")]
    assert lines and all("%" in ln and "s left" in ln for ln in lines)
    assert "sim " not in out.stdout.split("scenario default")[0]  # stdout: the results only
    assert "results:" in out.stdout
