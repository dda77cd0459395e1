"""compose.yaml: a Zenoh router plus one service per Shoal process, each a real `shoal` command.

Docker cannot run here, so this checks the file itself: it parses, the router listens on 7447,
every Shoal service connects to it in client mode, and each command parses with the real CLI
(so every subcommand and argument name exists). The same topology is run without Docker by
`shoal run --router` (its own test).
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
from pathlib import Path

import pytest

from shoal.cli import build_parser
from shoal.scenario import load

yaml = pytest.importorskip("yaml", reason="PyYAML missing: pip install pyyaml")

ROOT = Path(__file__).resolve().parents[1]
COMPOSE = yaml.safe_load((ROOT / "compose.yaml").read_text())
SHOAL = {name: s for name, s in COMPOSE["services"].items() if name != "zenoh"}


def test_router_service_and_one_service_per_process():
    router = COMPOSE["services"]["zenoh"]
    assert router["image"].startswith("eclipse/zenoh")
    assert "7447:7447" in router["ports"]
    vehicles = {v["id"] for v in load(ROOT / "scenarios" / "default.toml")["vehicles"]}
    assert set(SHOAL) == {"world", "supervisor", "recorder", "bridge"} | {
        f"vehicle-{i}" for i in vehicles}
    agent_ids = {int(s["command"][s["command"].index("--id") + 1])
                 for n, s in SHOAL.items() if n.startswith("vehicle-")}
    assert agent_ids == vehicles


@pytest.mark.parametrize("name", sorted(SHOAL))
def test_service_command_is_a_real_shoal_command(name):
    command = SHOAL[name]["command"]
    assert command[0] == "shoal"
    sub = command[1]
    if importlib.util.find_spec(f"shoal.commands.{sub}") is None:
        pytest.skip(f"shoal {sub} is not built yet")
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            args = build_parser().parse_args(command[1:])
    except SystemExit:
        pytest.fail(f"{name}: {' '.join(command)} does not parse: {err.getvalue().strip()}")
    assert args.zenoh_mode == "client"
    assert args.connect == ["tcp/zenoh:7447"]
    assert args.run == "compose"
    assert Path(args.scenario).name == "default.toml"


def test_world_waits_for_recorder_supervisor_and_bridge_like_shoal_run():
    args = build_parser().parse_args(SHOAL["world"]["command"][1:])
    assert set(args.wait_for) == {"recorder/0", "supervisor/0", "bridge/mavlink"}


def test_each_service_reads_only_its_own_password():
    assert COMPOSE["services"]["zenoh"]["secrets"] == ["shoal_credentials"]
    for name, service in SHOAL.items():
        args = build_parser().parse_args(service["command"][1:])
        assert service["secrets"] == [args.zenoh_user], name
        assert args.zenoh_password_file == f"/run/secrets/{args.zenoh_user}"
        assert COMPOSE["secrets"][args.zenoh_user]["file"] == \
            f"./secrets/{args.zenoh_user}.password"


def test_the_build_context_leaves_out_venv_runs_and_secrets_and_runs_unprivileged():
    ignored = (ROOT / ".dockerignore").read_text().split()
    assert {".venv", "runs", "secrets", ".git"} <= set(ignored)
    dockerfile = (ROOT / "Dockerfile").read_text()
    assert "\nUSER shoal\n" in dockerfile
