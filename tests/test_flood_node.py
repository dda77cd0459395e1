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
from shoal.runtime.node import (
    INBOX_CAP,
    MAX_PAYLOAD,
    VEHICLE_CAP,
    Node,
    kind_prefix,
    looks_like,
)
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
    tmp_path.mkdir(parents=True, exist_ok=True)
    path = tmp_path / "scenario.toml"
    scenario_mod.dump(sc, path)
    args = argparse.Namespace(run="intake", scenario=str(path), run_dir=str(tmp_path),
                              zenoh_mode="peer", connect=[],
                              listen=[f"tcp/127.0.0.1:{free_port()}"], zenoh_user=None,
                              zenoh_password_file=None)
    return Node(role, 1 if role == "agent" else 0, args)


def test_a_full_subscription_drops_and_every_arrival_is_counted_once(tmp_path):
    node = make_node(tmp_path)
    try:
        callbacks = {}
        node.bus.subscribe = lambda expr, cb, **kw: callbacks.setdefault(expr, cb)  # no network
        used: list[int] = []
        node.subscribe(node.keys.cmd("*"), Command, lambda key, msg: used.append(msg.tick))
        cmd_cb = callbacks[node.keys.cmd("*")]  # one subscription of the default cap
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


def test_valid_looking_flood_messages_are_refused_by_the_receivers_rules(tmp_path):
    """The flood's valid-looking payloads decode, and each receiver refuses them by its rule
    (counted as rejected): a stale Clock is not stepped again, a Command for another vehicle
    does not enter the world's TickRecord, an unknown control action makes no Event, an old
    priority vector does not replace the newer one."""
    from agents import process as agent_process
    from proto import VehicleState
    from simworld import world as world_process

    world_node = make_node(tmp_path / "w", "world")
    agent_node = make_node(tmp_path / "a", "agent")
    try:
        world = world_process.World(world_node, [])
        world.tick = 5
        world_node.payload = b""
        world.on_cmd(world_node.keys.cmd(1), Command(id=2, tick=5, u=[0.0, 0.0]))
        assert world.record_keys == [] and world.cmds == {}
        world.on_cmd(world_node.keys.cmd(1), Command(id=1, tick=5, u=[0.0, 0.0]))
        assert world.record_keys == [world_node.keys.cmd(1)] and 1 in world.cmds
        published = []
        world_node.publish = lambda key, msg: published.append(key)
        world.on_control(world_node.keys.control, FleetControl(action="flood"))
        assert published == [] and not world.paused and not world_node.stop.is_set()
        assert world_node.counters.rejected == {"foreign": {"cmd": 1},
                                                "unknown_action": {"control": 1}}

        agent = agent_process.Agent(agent_node, 1)
        states = [VehicleState(id=v, tick=k, t=0.1 * k, pose=[0.0, 0.0, 0.0], vel=[0.0, 0.0])
                  for k in (7,) for v in (1, 2, 3)]
        agent.on_clock(agent_node.keys.clock, Clock(tick=7, t=0.7, dt=0.1, states=states))
        assert agent.state is not None and agent.state.tick == 7
        agent.state = None  # stepped
        stale = [VehicleState(id=v, tick=0, t=0.0, pose=[0.0, 0.0, 0.0], vel=[0.0, 0.0])
                 for v in (1, 2, 3)]
        agent.on_clock(agent_node.keys.clock, Clock(tick=0, t=0.0, dt=0.1, states=stale))
        assert agent.state is None  # not taken again
        agent.on_priorities(agent_node.keys.priorities,
                            Priorities(t=1.0, priorities={"1": 3, "2": 2, "3": 1}))
        agent.on_priorities(agent_node.keys.priorities,
                            Priorities(t=0.0, priorities={"1": 1, "2": 1, "3": 1}))
        assert agent.priorities == {1: 3, 2: 2, 3: 1}
        agent.on_path(agent_node.keys.path(2), PathInfo(id=3, t=0.1, gamma=0.0, gamma_dot=0.0,
                                                        pose=[0.0, 0.0, 0.0], u=[0.0, 0.0]))
        agent.on_path(agent_node.keys.path(9), PathInfo(id=9, t=0.1, gamma=0.0, gamma_dot=0.0,
                                                        pose=[0.0, 0.0, 0.0], u=[0.0, 0.0]))
        assert agent.gates.path_heard == {} and agent.links.pending == []
        assert agent_node.counters.rejected == {"stale": {"clock": 1, "priorities": 1},
                                                "foreign": {"path": 2}}
    finally:
        world_node.close()
        agent_node.close()


def test_a_drain_that_is_done_takes_only_what_is_queued(tmp_path):
    """The recorder's stop under a flood: once the run is over (done) the drain takes the
    backlog and returns, though messages keep coming (it would wait for quiet until its cap)."""
    from proto import encode

    node = make_node(tmp_path)
    try:
        callbacks = {}
        node.bus.subscribe = lambda expr, cb, **kw: callbacks.setdefault(expr, cb)
        node.subscribe(node.keys.cmd("*"), Command, lambda key, msg: None)
        cb = callbacks[node.keys.cmd("*")]
        payload = encode(Command(id=1, tick=1, u=[0.0, 0.0]))
        for _ in range(10):
            cb(node.keys.cmd(1), payload)
        n = [0]

        def done() -> bool:  # a flood: every check finds one more message arrived
            cb(node.keys.cmd(1), payload)
            n[0] += 1
            return True

        assert node.drain(quiet_s=60.0, cap_s=60.0, done=done) == 11
        assert n[0] == 1 and node.inbox.qsize() == 0
    finally:
        node.close()


def test_a_flood_on_one_vehicles_cmd_key_never_drops_anothers_commands(tmp_path):
    """The world hears each vehicle's cmd key through a subscription of its own: a flood that
    fills vehicle 1's share of the inbox leaves vehicle 2's Commands queued and applied, and
    a key of an id the scenario does not have is not subscribed at all."""
    from proto import encode
    from simworld import world as world_process

    node = make_node(tmp_path)
    try:
        callbacks = {}
        node.bus.subscribe = lambda expr, cb, **kw: callbacks.setdefault(expr, cb)  # no network
        world = world_process.World(node, [])
        world_process.subscribe(node, world)
        ids = [v["id"] for v in node.scenario["vehicles"]]
        assert {node.keys.cmd(v) for v in ids} <= set(callbacks)
        assert node.keys.cmd("*") not in callbacks and node.keys.cmd(99) not in callbacks
        world.tick, world.tick_deadline = 5, float("inf")
        flood = encode(Command(id=1, tick=5, u=[0.0, 0.0]))
        for _ in range(3 * INBOX_CAP):
            callbacks[node.keys.cmd(1)](node.keys.cmd(1), flood)
        callbacks[node.keys.cmd(2)](node.keys.cmd(2), encode(Command(id=2, tick=5, u=[0.5, 0.0])))
        assert node.counters.as_dict()["inbox_dropped"]["cmd"] == 3 * INBOX_CAP - VEHICLE_CAP
        assert node.inbox.qsize() == VEHICLE_CAP + 1
        node.drain()
        assert world.cmds[2].u == [0.5, 0.0]  # vehicle 2's Command was not dropped
    finally:
        node.close()
