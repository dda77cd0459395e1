"""compose.yaml: a Zenoh router plus one service per Shoal process, each a real `shoal` command.

Docker cannot run here, so this checks the file itself: it parses, the router listens on 7447,
every Shoal service connects to it in client mode, and each command parses with the real CLI
(so every subcommand and argument name exists). What `shoal run --router --mavlink URL
--foxglove` would start is read from the launcher's own plan: the same processes, the same
waits of the world and the same Zenoh users. The same topology is run without Docker by
`shoal run --router` (its own test); `shoal summary`, what the summary service runs, has its
own test (tests/test_summary_command.py).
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
SHOAL = {name: s for name, s in COMPOSE["services"].items() if name not in ("zenoh", "summary")}
SUMMARY = COMPOSE["services"]["summary"]


def args_of(service: dict):
    return build_parser().parse_args(service["command"][1:])


@pytest.fixture(scope="module")
def shoal_run(tmp_path_factory):
    """The processes `shoal run --router --mavlink URL --foxglove` plans for the default
    scenario (planned, not started): name -> argv after `python -m shoal`."""
    from shoal.fleet.launcher import Launcher, RunOptions

    launcher = Launcher(RunOptions(out=tmp_path_factory.mktemp("plan") / "run", router=True,
                                   mavlink="udpout:127.0.0.1:14550", foxglove=8765, quiet=True))
    launcher.plan()
    return {c.role + (f"-{c.ident}" if c.ident else ""): c.argv[3:] for c in launcher.children}


def option(argv: list[str], name: str) -> list[str]:
    return [argv[i + 1] for i, a in enumerate(argv[:-1]) if a == name]


def test_router_service_and_one_service_per_process():
    router = COMPOSE["services"]["zenoh"]
    assert router["image"].startswith("eclipse/zenoh")
    assert "7447:7447" in router["ports"]
    vehicles = {v["id"] for v in load(ROOT / "scenarios" / "default.toml")["vehicles"]}
    assert set(SHOAL) == {"world", "supervisor", "recorder", "bridge", "foxglove"} | {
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


def process_of(name: str) -> str:
    """The launcher's name of the process a compose service runs."""
    return f"agent-{args_of(SHOAL[name]).id}" if name.startswith("vehicle-") else name


def test_the_processes_are_those_of_shoal_run_with_both_bridges(shoal_run):
    assert {process_of(n) for n in SHOAL} | {"router"} == set(shoal_run)


def test_world_waits_for_recorder_supervisor_and_both_bridges_like_shoal_run(shoal_run):
    args = args_of(SHOAL["world"])
    assert set(args.wait_for) == {"recorder/0", "supervisor/0", "bridge/mavlink",
                                  "bridge/foxglove"}
    assert sorted(args.wait_for) == sorted(option(shoal_run["world"], "--wait-for"))


def test_each_service_is_the_zenoh_user_of_shoal_run_and_reads_only_its_password(shoal_run):
    assert COMPOSE["services"]["zenoh"]["secrets"] == ["shoal_credentials"]
    for name, service in SHOAL.items():
        args = args_of(service)
        assert [args.zenoh_user] == option(shoal_run[process_of(name)], "--zenoh-user"), name
        assert service["secrets"] == [args.zenoh_user], name
        assert args.zenoh_password_file == f"/run/secrets/{args.zenoh_user}"
        assert COMPOSE["secrets"][args.zenoh_user]["file"] == \
            f"./secrets/{args.zenoh_user}.password"
    assert "secrets" not in SUMMARY  # it reads files only: no Zenoh session, no password


def test_live_foxglove_on_8765_published_on_the_hosts_loopback_only():
    fox = SHOAL["foxglove"]
    args = args_of(fox)
    assert (args.command, args.bridge_kind, args.port) == ("bridge", "foxglove", 8765)
    assert args.host == "0.0.0.0"  # inside its container: reachable through the published port
    assert fox["ports"] == ["127.0.0.1:8765:8765"]


def test_summary_is_written_once_the_world_and_every_vehicle_have_ended():
    vehicles = {n for n in SHOAL if n.startswith("vehicle-")}
    assert SUMMARY["depends_on"] == {
        n: {"condition": "service_completed_successfully"} for n in {"world"} | vehicles}
    args, world = args_of(SUMMARY), args_of(SHOAL["world"])
    assert args.command == "summary"
    assert (str(args.run_dir), args.scenario) == (world.run_dir, world.scenario)
    assert "./runs:/runs" in SUMMARY["volumes"]


def test_only_the_summary_ends_up_with_abort_on_container_exit():
    """`up --abort-on-container-exit` stops every container at the first exit of an attached
    one: the world and the vehicles (which end on their own) are not attached, so that first
    exit is the summary's; the attached others run until they are stopped."""
    attached = {n for n, s in COMPOSE["services"].items() if s.get("attach", True)}
    assert attached == {"zenoh", "supervisor", "recorder", "bridge", "foxglove", "summary"}


def test_the_build_context_leaves_out_venv_runs_and_secrets_and_runs_unprivileged():
    ignored = (ROOT / ".dockerignore").read_text().split()
    assert {".venv", "runs", "secrets", ".git"} <= set(ignored)
    dockerfile = (ROOT / "Dockerfile").read_text()
    assert "\nUSER shoal\n" in dockerfile
    uid = dockerfile.split("--uid ")[1].split()[0]
    # compose runs as SHOAL_UID:SHOAL_GID (./runs and the secrets stay the host user's), else
    # as the image's user; never root by default
    for name, service in SHOAL.items():
        assert service["user"] == f"${{SHOAL_UID:-{uid}}}:${{SHOAL_GID:-{uid}}}", name
    assert SUMMARY["user"] == SHOAL["world"]["user"]


def test_the_image_has_the_shipped_scenarios_and_problems():
    """`pip install .` in the Dockerfile needs setup.py and the scenarios/ and problems/
    folders (the packages shoal.scenarios and shoal.problems)."""
    copied = {src for line in (ROOT / "Dockerfile").read_text().splitlines()
              if line.startswith("COPY ") for src in line.split()[1:-1]}
    assert {"pyproject.toml", "setup.py", "LICENSE", "README.md", "scenarios", "problems",
            "shoal", "proto", "agents", "supervisor", "simworld"} <= copied
