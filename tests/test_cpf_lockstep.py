"""CPF fleets decided without serialisation, in the in-process lockstep model of
tests/cpf_lockstep.py: every vehicle on its neighbours' PathInfo of the previous tick."""

from __future__ import annotations

import numpy as np
from cpf_lockstep import run_lockstep


def test_a_crossing_that_chatters_in_place_is_reported_as_a_deadlock() -> None:
    """The crossing without priorities and with the thesis rows on both sides of each pair
    (reciprocal = false): the rates chatter between +v_d and -v_d, so no path speed is small,
    and nobody passes the crossing; the deadlock detector flags it from the net progress."""
    run = run_lockstep("cpf_crossing.toml", 10.0,
                       overrides=["priorities=false", "controller.reciprocal=false"])
    assert run.order == []  # nobody passed the crossing
    assert all(np.abs(th[-100:]).mean() > 0.9 * 2.0 for th in run.theta.values())
    assert run.deadlock


STAR_SEEDS = (0, 1)  # the seed draws when each agent receives Algorithm 1's new vector


def test_star_decided_at_once_keeps_d_s_and_everybody_passes() -> None:
    """cpf_star without a priority order inside the tick (every vehicle on the PathInfo of the
    previous tick): with the half pair rows no vehicle or virtual point comes inside D_s,
    no QP falls back, all eight pass the centre and nothing deadlocks, for every seed."""
    for seed in STAR_SEEDS:
        run = run_lockstep("cpf_star.toml", 14.0, seed, ["network.priority_order=false"])
        assert run.min_distance >= run.safety_distance, seed
        assert run.min_virtual_distance >= run.safety_distance, seed
        assert run.fallbacks == 0, seed
        assert sorted(run.order) == list(range(1, 9)), seed
        assert not run.deadlock, seed


def test_star_decided_at_once_with_the_gated_rows_alone_comes_inside_d_s() -> None:
    """The same fleet with the thesis' gated rows only (shared = false): a lower-priority
    vehicle on the one-tick-old rate of a higher one that jumps comes inside D_s."""
    run = run_lockstep("cpf_star.toml", 14.0, 0,
                       ["network.priority_order=false", "controller.shared=false"])
    assert min(run.min_distance, run.min_virtual_distance) < run.safety_distance
    assert run.fallbacks > 0


BURSTY_LOSS = 'network.loss={model="gilbert_elliott",rate=0.3,burst=5}'


def test_star_under_bursty_loss_keeps_d_s_with_the_half_rows() -> None:
    """30 % Gilbert-Elliott loss in bursts of 5 on every vehicle link: estimates are often
    several ticks old, and differently old on the two sides of a pair. The half rows, whose
    radii grow with each estimate's age, keep every vehicle and virtual point outside D_s
    without a fallback, and all eight still pass the centre."""
    for seed in (0, 3):
        run = run_lockstep("cpf_star.toml", 30.0, seed, [BURSTY_LOSS])
        assert run.min_distance >= run.safety_distance, seed
        assert run.min_virtual_distance >= run.safety_distance, seed
        assert run.fallbacks == 0, seed
        assert sorted(run.order) == list(range(1, 9)), seed
        assert not run.deadlock, seed


def test_star_under_bursty_loss_with_the_shared_rows_comes_inside_d_s() -> None:
    """The same loss with the shared rows (4.30s)/(4.27s), which need both vehicles of a pair
    to hold the same one-tick-old numbers: a vehicle comes inside D_s."""
    run = run_lockstep("cpf_star.toml", 14.0, 3, [BURSTY_LOSS, 'controller.pair_rows="shared"'])
    assert min(run.min_distance, run.min_virtual_distance) < run.safety_distance


def test_a_dead_neighbour_known_by_its_token_does_not_stall_the_crossing() -> None:
    """An agent gone for 2 s (vehicle stopped by the world) under bursty loss: with its token's
    loss known, the others' rows stop growing its uncertainty and the crossing goes on; without,
    it stalls (flagged a deadlock) until the agent is back. D_s holds in both."""
    for seed in range(3):
        runs = {tokens: run_lockstep("cpf_crossing.toml", 12.0, seed, [BURSTY_LOSS],
                                     outage=(2, 3.0, 5.0), tokens=tokens)
                for tokens in (False, True)}
        for run in runs.values():
            assert run.min_distance >= run.safety_distance
            assert run.min_virtual_distance >= run.safety_distance
            assert run.fallbacks == 0
            assert len(run.order) == 3
        assert runs[False].deadlock and not runs[True].deadlock
