"""Credentials, generated access control and the compose deployment (shoal/fleet/security.py)."""

import json
import os
import stat
from pathlib import Path

import pytest

from shoal.fleet.security import (
    CredentialsError,
    acl_config,
    fleet_users,
    prepare,
    put_keys,
    token_keys,
)
from shoal.runtime.transport import password_for

ROOT = Path(__file__).resolve().parents[1]


def test_each_user_may_put_only_on_its_own_keys():
    assert put_keys("agent-2", "r") == ["shoal/r/vehicle/2/cmd", "shoal/r/vehicle/2/path",
                                        "shoal/r/events"]
    assert "shoal/r/clock" in put_keys("world", "r")
    assert put_keys("supervisor", "r") == ["shoal/r/supervisor/priorities", "shoal/r/events"]
    # each bridge its own user and token: the MAVLink bridge cannot pose as the Foxglove one
    assert token_keys("bridge", "r") == ["shoal/r/alive/bridge/mavlink"]
    assert token_keys("foxglove", "r") == ["shoal/r/alive/bridge/foxglove"]
    acl = acl_config("r", fleet_users([1, 2], bridge=False))
    assert acl["default_permission"] == "deny"
    ingress_put = [r for r in acl["rules"] if r["flows"] == ["ingress"]]
    assert all("shoal/r/clock" not in r["key_exprs"] for r in ingress_put
               if r["id"] != "put-world")


def test_generated_credentials_are_private_and_per_user(tmp_path):
    creds = prepare(tmp_path, ["world", "agent-1"], None)
    assert creds.passwords["world"] != creds.passwords["agent-1"]
    for f in (creds.dictionary_file, creds.password_file("agent-1")):
        assert stat.S_IMODE(os.stat(f).st_mode) == 0o600
    assert stat.S_IMODE(os.stat(creds.directory).st_mode) == 0o700
    assert creds.password_file("agent-1").read_text().strip() == creds.passwords["agent-1"]


def test_a_credentials_file_must_cover_every_user(tmp_path):
    f = tmp_path / "creds"
    f.write_text("world:abc\n")
    with pytest.raises(CredentialsError, match="no password for agent-1"):
        prepare(tmp_path / "run", ["world", "agent-1"], f)
    f.write_text("world abc\n")
    with pytest.raises(CredentialsError, match="expected user:password"):
        prepare(tmp_path / "run", ["world"], f)


def test_password_file_is_a_password_or_a_fleet_credentials_file():
    assert password_for("s3cret\n", "world") == "s3cret"
    assert password_for("world:a\nagent-1:b\n", "agent-1") == "b"
    with pytest.raises(ValueError, match="no password for user 'x'"):
        password_for("world:a\n", "x")


def test_compose_router_config_matches_the_generated_acl():
    text = (ROOT / "deploy" / "zenohd.json5").read_text()
    conf = json.loads("\n".join(ln for ln in text.splitlines() if not ln.startswith("//")))
    assert conf["access_control"] == acl_config("compose", fleet_users([1, 2, 3], bridge=True))
    assert conf["transport"]["auth"]["usrpwd"]["dictionary_file"] == \
        "/run/secrets/shoal_credentials"
    assert not (ROOT / "secrets").exists() or not any((ROOT / "secrets").iterdir())
