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
    previous tick): with the shared pair rows no vehicle or virtual point comes inside D_s,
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
