"""Fleet membership and access control for the router topology (docs/faults.md, security).

Zenoh's own `transport/auth/usrpwd` authenticates every session at the router against a
`dictionary_file` of `user:password` lines; Zenoh's `access_control` on the router, generated
here from the scenario, decides which user may put on which key (default deny):

    world        clock (the tick's measurements ride on it), world/record, world/progress,
                 events
    agent-<id>   vehicle/<id>/cmd (with its diagnostics), vehicle/<id>/path, events
    supervisor   supervisor/priorities, events
    bridge, foxglove, launcher   control, events
    recorder     events

Everyone may subscribe and query under shoal/<run>/**; each user may declare only its own
liveliness token (world alive/world/0, agent-<id> alive/agent/<id>, supervisor, recorder, bridge
alive/bridge/mavlink, foxglove alive/bridge/foxglove): agent 1 cannot make the fleet believe
vehicle 2 is alive. The router forwards (egress) every put and token.

Two routers (`shoal run --routers 2`, docs/deployment.md): each has its own dictionary and
access control for its own clients; router-2 authenticates at the router as user `router-2`,
which may put and declare what the users behind it may (and nothing else), and router-2 admits
from the router (named by its pinned Zenoh id, the endpoint router-2 chose to connect to) what
the router's users may. Credentials are generated per run
(secrets.token_urlsafe) into RUN_DIR/credentials/ (directory 0700, files 0600) or read from a
`user:password` file.
"""

from __future__ import annotations

import json
import os
import secrets
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from shoal.errors import ShoalError

NON_PUT = ["declare_subscriber", "declare_queryable", "query", "reply",
           "declare_liveliness_subscriber", "liveliness_query"]


class CredentialsError(ShoalError):
    exit_code = 2


def fleet_users(vehicle_ids: list[int], bridge: bool) -> list[str]:
    users = ["world", "supervisor", "recorder", "launcher"] + [f"agent-{v}" for v in vehicle_ids]
    return users + (["bridge", "foxglove"] if bridge else [])  # the MAVLink and Foxglove bridges


def put_keys(user: str, run: str) -> list[str]:
    root = f"shoal/{run}"
    own = {
        "world": ["clock", "world/record", "world/progress"],
        "supervisor": ["supervisor/priorities"],
        "bridge": ["control"],
        "foxglove": ["control"],
        "launcher": ["control"],
        "recorder": [],
    }.get(user)
    if own is None:
        vid = user.removeprefix("agent-")
        own = [f"vehicle/{vid}/{k}" for k in ("cmd", "path")]
    return [f"{root}/{k}" for k in [*own, "events"]]


def token_keys(user: str, run: str) -> list[str]:
    """The liveliness tokens `user` may declare: its own (no one speaks for another)."""
    root = f"shoal/{run}/alive"
    own = {"world": ["world/0"], "supervisor": ["supervisor/0"], "recorder": ["recorder/0"],
           "bridge": ["bridge/mavlink"], "foxglove": ["bridge/foxglove"], "launcher": []}.get(user)
    if own is None:
        own = [f"agent/{user.removeprefix('agent-')}"]
    return [f"{root}/{k}" for k in own]


def router_zid() -> str:
    """A Zenoh id for a router, pinned so the other router's access control can name it:
    32 hex digits, the first never 0 (Zenoh writes ids without leading zeros)."""
    return format(secrets.randbits(127) | 1 << 126, "032x")


# another router: (subject id, Zenoh subject such as {"usernames": [...]} or {"zids": [...]},
# the users whose puts and tokens come through it)
Peer = tuple[str, dict[str, Any], list[str]]


def acl_config(run: str, users: list[str], peers: list[Peer] | None = None) -> dict[str, Any]:
    """A router's `access_control` table (Zenoh 1.x shape) for its own `users` and the
    routers it is linked to (`peers`)."""
    root = f"shoal/{run}/**"
    rules: list[dict[str, Any]] = [
        {"id": "fleet-declare", "permission": "allow", "flows": ["ingress", "egress"],
         "messages": NON_PUT, "key_exprs": [root]},
        {"id": "fleet-forward", "permission": "allow", "flows": ["egress"],
         "messages": ["put", "delete", "liveliness_token"], "key_exprs": [root]},
    ]
    subjects: list[dict[str, Any]] = [{"id": "fleet", "usernames": list(users)}]
    policies: list[dict[str, Any]] = [{"rules": ["fleet-declare", "fleet-forward"],
                                       "subjects": ["fleet"]}]
    for u in users:
        rules.append({"id": f"put-{u}", "permission": "allow", "flows": ["ingress"],
                      "messages": ["put"], "key_exprs": put_keys(u, run)})
        own_rules = [f"put-{u}"]
        if tokens := token_keys(u, run):
            rules.append({"id": f"token-{u}", "permission": "allow", "flows": ["ingress"],
                          "messages": ["liveliness_token"], "key_exprs": tokens})
            own_rules.append(f"token-{u}")
        subjects.append({"id": f"user-{u}", "usernames": [u]})
        policies.append({"rules": own_rules, "subjects": [f"user-{u}"]})
    for name, subject, behind in peers or []:
        puts = sorted({k for u in behind for k in put_keys(u, run)})
        tokens = sorted({k for u in behind for k in token_keys(u, run)})
        rules.append({"id": f"put-{name}", "permission": "allow", "flows": ["ingress"],
                      "messages": ["put"], "key_exprs": puts})
        own_rules = [f"put-{name}"]
        if tokens:
            rules.append({"id": f"token-{name}", "permission": "allow", "flows": ["ingress"],
                          "messages": ["liveliness_token"], "key_exprs": tokens})
            own_rules.append(f"token-{name}")
        subjects.append({"id": f"router-{name}", **subject})
        policies[0]["subjects"].append(f"router-{name}")
        policies.append({"rules": own_rules, "subjects": [f"router-{name}"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def pair_acls(run: str, near: list[str], far: list[str], router_zid: str) -> dict[str, Any]:
    """The access control of two linked routers: `router` for its users (`near`) and
    router-2's user; `router-2` for its users (`far`) and the router (by its Zenoh id)."""
    return {"router": acl_config(run, near, [("router-2", {"usernames": ["router-2"]}, far)]),
            "router-2": acl_config(run, far, [("router", {"zids": [router_zid]}, near)])}


def router_extra(dictionary_file: Path, acl: dict[str, Any] | None) -> dict[str, Any]:
    extra: dict[str, Any] = {"transport/auth/usrpwd/dictionary_file": str(dictionary_file)}
    if acl is not None:
        extra["access_control"] = acl
    return extra


def read_credentials(path: Path) -> dict[str, str]:
    """`user:password` lines (blank lines and # comments ignored)."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise CredentialsError(f"{path}: cannot read credentials: {exc.strerror}") from None
    out: dict[str, str] = {}
    for n, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        user, sep, pw = line.partition(":")
        if not sep or not user or not pw:
            raise CredentialsError(f"{path}:{n}: expected user:password")
        out[user] = pw
    return out


@dataclass
class FleetCredentials:
    passwords: dict[str, str]
    directory: Path

    def password_file(self, user: str) -> Path:
        return self.directory / f"{user}.password"

    @property
    def dictionary_file(self) -> Path:
        return self.directory / "dictionary"

    def user_args(self, user: str) -> list[str]:
        return ["--zenoh-user", user, "--zenoh-password-file", str(self.password_file(user))]


def _write_private(path: Path, text: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.chmod(path, 0o600)


def prepare(run_dir: Path, users: list[str], source: Path | None) -> FleetCredentials:
    """Generate (or read from `source`) one password per user into RUN_DIR/credentials/."""
    if source is not None:
        given = read_credentials(source)
        missing = [u for u in users if u not in given]
        if missing:
            raise CredentialsError(f"{source}: no password for {', '.join(missing)}")
        passwords = {u: given[u] for u in users}
    else:
        passwords = {u: secrets.token_urlsafe(18) for u in users}
    directory = run_dir / "credentials"
    directory.mkdir(mode=0o700, exist_ok=True)
    os.chmod(directory, 0o700)
    creds = FleetCredentials(passwords, directory)
    _write_private(creds.dictionary_file, "".join(f"{u}:{p}\n" for u, p in passwords.items()))
    for u, p in passwords.items():
        _write_private(creds.password_file(u), p + "\n")
    return creds


def write_dictionary(path: Path, creds: FleetCredentials, users: list[str]) -> None:
    """A router's dictionary: the `user:password` lines of the users it admits."""
    _write_private(path, "".join(f"{u}:{creds.passwords[u]}\n" for u in users))


def write_acl(path: Path, acl: dict[str, Any]) -> None:
    path.write_text(json.dumps(acl, indent=1))
