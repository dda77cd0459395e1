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
