"""When a neighbour is known still (agents/still.py): the intervals a vehicle derives from a
neighbour's liveliness token, and the half rows' radii that stop growing over them."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from agents.controller import Neighbour
from agents.controllers import make_controller
from agents.still import StillNeighbours, still_time
from shoal.scenario import load

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
DT = 0.02


def test_a_lost_token_starts_an_interval_after_the_ticks_the_dead_agent_may_still_move() -> None:
    still = StillNeighbours(DT, hold_s=0.5)
    still.gone(2, 3.0)
    assert still.vehicle[2] == [(3.0 + 2 * DT + 0.5, math.inf)]  # last tick + its hold
    assert still.gamma[2] == [(3.0 + 2 * DT, math.inf)]  # nobody steps its path variable
    still.gone(2, 3.5)  # a second loss report while gone changes nothing
    assert len(still.vehicle[2]) == 1


def test_a_returning_token_closes_the_interval_one_tick_before_it_was_seen() -> None:
    still = StillNeighbours(DT, hold_s=0.0)
    still.gone(3, 2.0)
    still.back(3, 4.0)
    assert still.vehicle[3] == [(2.0 + 2 * DT, 4.0 - DT)]
    assert still_time(still.vehicle[3], 0.0, 10.0) == 4.0 - DT - (2.0 + 2 * DT)
    assert still_time(still.vehicle[3], 3.0, 3.5) == 0.5
    still.gone(3, 5.0)
    still.back(3, 5.02)  # back before the interval could start: nothing was still
    assert still.vehicle[3] == [(2.0 + 2 * DT, 4.0 - DT)]


def test_a_restarted_neighbours_virtual_point_is_unknown_until_it_speaks_again() -> None:
    sc = load(SCENARIOS / "cpf_star.toml", [])
    ctrl = make_controller(sc["vehicles"][0], sc, "vehicles[0]")
    j = sc["vehicles"][1]
    old = Neighbour(j["id"], 1.0, 1.0, 0.5, 2.0, np.array([*j["start"][:2], 0.0]),
                    np.array([1.0, 0.0]))
    still = StillNeighbours(DT, hold_s=0.0)
    still.gone(j["id"], 1.5)
    still.back(j["id"], 3.0)  # it re-initialises its gamma: no rate bound covers the jump
    _, r_d, r_x = ctrl._half_pair(old, 3.5, DT, still)
    assert r_d == math.inf and math.isfinite(r_x)  # its vehicle still moves continuously
    still.prune(j["id"], 1.0)  # a late PathInfo of the old incarnation: still unknown
    assert j["id"] in still.rejoined
    still.prune(j["id"], 3.2)  # sent after it came back
    assert j["id"] not in still.rejoined


def test_intervals_before_the_newest_pathinfo_are_forgotten() -> None:
    still = StillNeighbours(DT, hold_s=0.0)
    still.gone(1, 1.0)
    still.back(1, 2.0)
    still.gone(1, 3.0)
    still.prune(1, 2.5)
    assert still.vehicle[1] == [(3.0 + 2 * DT, math.inf)]


def test_half_row_radii_stop_growing_while_the_neighbour_is_still() -> None:
    sc = load(SCENARIOS / "cpf_star.toml", [])
    ctrl = make_controller(sc["vehicles"][0], sc, "vehicles[0]")
    j = sc["vehicles"][1]
    nb = Neighbour(j["id"], 1.0, 1.0, 0.5, 2.0, np.array([*j["start"][:2], 0.0]),
                   np.array([1.0, 0.0]))
    t_now = 4.0
    _, r_d, r_x = ctrl._half_pair(nb, t_now, DT)
    missing = t_now - 1.0 - DT  # (the controller cuts 1e-9 s off: rel_tol 1e-7 below)
    assert math.isclose(r_x, missing * ctrl.speed_limit, rel_tol=1e-7)  # the age is cut by 1e-9 s
    still = StillNeighbours(DT, hold_s=0.0)
    still.gone(j["id"], 1.5)  # gone half a second after its last PathInfo
    _, r_d2, r_x2 = ctrl._half_pair(nb, t_now, DT, still)
    moving = 1.5 + 2 * DT - (1.0 + DT)  # from one tick after its PathInfo to the stop
    assert math.isclose(r_x2, moving * ctrl.speed_limit, rel_tol=1e-7)  # no current
    assert math.isclose(r_d2 / r_d, moving / missing, rel_tol=1e-7)
