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
