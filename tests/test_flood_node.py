"""A process's intake under a flood (runtime/node.py): what proto.encode writes is never refused
before decoding, what cannot be a message is, a full subscription drops and counts, and every
arrival ends up in exactly one counter of the stats file."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest
from fleet import SCENARIOS

from proto import Clock, Command, Event, FleetControl, Keys, PathInfo, Priorities, TickRecord
from shoal import scenario as scenario_mod
from shoal.fleet.fuzz import FAMILIES, accounts, bad_payloads, flood_pool, flood_targets, template
from shoal.runtime.node import INBOX_CAP, MAX_PAYLOAD, Node, kind_prefix, looks_like
from shoal.runtime.transport import free_port

KINDS = (Clock, Command, PathInfo, Priorities, FleetControl, TickRecord, Event)


@pytest.mark.parametrize("kind", KINDS, ids=lambda k: k.KIND)
def test_encoded_messages_pass_the_check_before_decode(kind):
    """Honest traffic is never refused early: every valid message of the flood's pool and the
    fuzzer's templates, and the truncated family (it keeps the tag) goes on to decode."""
    from proto import encode

    prefix = kind_prefix(kind)
    assert looks_like(encode(template(kind)), prefix, MAX_PAYLOAD)
    others = [k for k in KINDS if k is not kind]
    assert not any(looks_like(encode(template(k)), prefix, MAX_PAYLOAD) for k in others)
    early = {f for f, p in (next(g) for g in [bad_payloads(kind, np.random.default_rng(1))]
                            for _ in range(len(FAMILIES)))
             if not looks_like(p, prefix, MAX_PAYLOAD)}
    assert "truncated" not in early and "random_bytes" in early


def make_node(tmp_path, role: str = "world") -> Node:
    sc = scenario_mod.load(SCENARIOS / "default.toml")
    path = tmp_path / "scenario.toml"
    scenario_mod.dump(sc, path)
    args = argparse.Namespace(run="intake", scenario=str(path), run_dir=str(tmp_path),
                              zenoh_mode="peer", connect=[],
                              listen=[f"tcp/127.0.0.1:{free_port()}"], zenoh_user=None,
                              zenoh_password_file=None)
    return Node(role, 0, args)


def test_a_full_subscription_drops_and_every_arrival_is_counted_once(tmp_path):
    node = make_node(tmp_path)
    try:
        callbacks = {}
        node.bus.subscribe = lambda expr, cb: callbacks.setdefault(expr, cb)  # no network
        used: list[int] = []
        node.subscribe(node.keys.cmd("*"), Command, lambda key, msg: used.append(msg.tick))
        cmd_cb = callbacks[node.keys.cmd("*")]
        pool = flood_pool(flood_targets(Keys("intake"), [1, 2]), [1, 2], seed=2)
        flood = pool["shoal/intake/vehicle/1/cmd"]
        # the main loop is held: the first INBOX_CAP that pass the check are queued
        from proto import encode

        honest = [encode(Command(id=1, tick=k, u=[0.0, 0.0])) for k in range(INBOX_CAP)]
        for p in honest:
            cmd_cb(node.keys.cmd(1), p)
        for p in flood:
            cmd_cb(node.keys.cmd(1), p)
        counters = node.counters.as_dict()
        early = counters["malformed_before_decode"].get("cmd", 0)
        assert counters["inbox_dropped"]["cmd"] == len(flood) - early
        assert node.drain() == INBOX_CAP
        assert used == list(range(INBOX_CAP))  # in arrival order, none lost
        for p in flood[:5]:  # after the drain there is room again; left queued at the stop
            cmd_cb(node.keys.cmd(1), p)
        node.write_outputs()
        cmd_cb(node.keys.cmd(1), honest[0])  # after the counters are final: not taken
        assert node.inbox.empty()
    finally:
        node.close()
    a = accounts(tmp_path / "stats")["world"]
    assert a["balanced"]
    assert a["arrived"] == INBOX_CAP + len(flood) + 5
    assert a["delivered"] == INBOX_CAP and a["used"] == INBOX_CAP
    assert a["left_at_stop"] + a["malformed_before_decode"] - early == 5
    stats = json.loads((tmp_path / "stats" / "world.json").read_text())
    assert stats["malformed_dropped"]["cmd"] >= early  # early rejects are malformed too
