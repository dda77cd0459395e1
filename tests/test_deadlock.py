"""Deadlock detection and crossing order from series (shoal.results.deadlock)."""

from __future__ import annotations

import numpy as np

from shoal.results.deadlock import crossing_order, detect_deadlock

V_D = 2.0
T = np.arange(0.0, 10.0, 0.1)


def stall(t0: float, t1: float) -> np.ndarray:
    """Path speed v_d except for a stall (1 % of v_d) on [t0, t1)."""
    return np.where((T >= t0) & (T < t1), 0.01 * V_D, V_D)


def test_all_vehicles_stalled_for_more_than_two_seconds_is_a_deadlock() -> None:
    speeds = {1: stall(3.0, 6.0), 2: stall(3.0, 7.0)}
    pos = {i: np.column_stack([T, i * np.ones_like(T)]) for i in speeds}
    dl = detect_deadlock(T, speeds, V_D, pos)
    assert dl["detected"]
    assert dl["time_s"] == T[T >= 3.0][0]  # onset: first sample where both are slow
    assert dl["detected_at_s"] - dl["time_s"] > 2.0
    assert dl["positions"] == {1: [dl["time_s"], 1.0], 2: [dl["time_s"], 2.0]}


def test_short_stall_or_one_moving_vehicle_is_no_deadlock() -> None:
    assert not detect_deadlock(T, {1: stall(3.0, 4.5), 2: stall(3.0, 4.5)}, V_D)["detected"]
    assert not detect_deadlock(T, {1: stall(3.0, 9.0), 2: np.full_like(T, V_D)}, V_D)["detected"]
    # 6 % of v_d is above the 5 % threshold
    assert not detect_deadlock(T, {1: np.full_like(T, 0.06 * V_D)}, V_D)["detected"]


def test_stall_after_a_vehicle_reached_its_path_end_is_no_deadlock() -> None:
    speeds = {1: stall(5.0, 10.0), 2: stall(5.0, 10.0)}
    gamma = {i: np.cumsum(speeds[i]) * 0.1 for i in speeds}
    ended = {1: float(gamma[1][40]), 2: 1e9}  # vehicle 1 reaches its end at t = 4 s
    assert not detect_deadlock(T, speeds, V_D, gamma=gamma, path_length=ended)["detected"]
    assert detect_deadlock(T, speeds, V_D, gamma=gamma, path_length={1: 1e9, 2: 1e9})["detected"]


def test_crossing_order_follows_the_passing_times() -> None:
    # straight lines through the origin, constant speeds: vehicle i passes at s0_i / v_i
    s0 = {1: 4.0, 2: 3.0, 3: 8.0, 4: 30.0}
    v = {1: 1.0, 2: 2.0, 3: 1.0, 4: 1.0}
    dirs = {1: np.array([1.0, 0.0]), 2: np.array([0.0, 1.0]), 3: np.array([-1.0, 1.0]) / 2**0.5,
            4: np.array([0.0, -1.0])}
    traj = {i: (-s0[i] + v[i] * T)[:, None] * dirs[i] for i in s0}
    expected = sorted((s0[i] / v[i], i) for i in (1, 2, 3))  # vehicle 4 never gets there
    for given in (dirs, None):  # the direction of travel defaults to first -> last sample
        out = crossing_order(T, traj, np.zeros(2), given)
        assert out["order"] == [i for _, i in expected]
        assert np.allclose(out["times_s"], [t for t, _ in expected], atol=1e-9)


def test_a_vehicle_that_stops_before_the_point_has_not_passed() -> None:
    traj = {1: np.column_stack([np.minimum(-5.0 + T, -0.5), np.zeros_like(T)])}
    assert crossing_order(T, traj, np.zeros(2), {1: np.array([1.0, 0.0])})["order"] == []


def chatter(t0: float, creep: float) -> tuple[np.ndarray, np.ndarray]:
    """Path speed v_d up to t0, then alternating +-v_d each sample (a fallback flipping the
    rate) on top of a net `creep` (fraction of v_d); returns (speed, gamma)."""
    flip = np.where(np.arange(T.size) % 2 == 0, V_D, -V_D)
    speed = np.where(T < t0, V_D, flip + creep * V_D)
    gamma = np.concatenate([[0.0], np.cumsum(speed[:-1]) * 0.1])
    return speed, gamma


def test_a_fleet_that_chatters_in_place_is_a_deadlock() -> None:
    """|gamma_dot| stays at v_d, so the speed test alone sees no stall, but nobody gets
    anywhere from t = 3 s: the net progress over more than 2 s is below 5 % of v_d."""
    series = {i: chatter(3.0, 0.0) for i in (1, 2, 3)}
    speeds = {i: s for i, (s, _) in series.items()}
    gamma = {i: g for i, (_, g) in series.items()}
    assert not detect_deadlock(T, speeds, V_D)["detected"]  # without gamma: speeds only
    dl = detect_deadlock(T, speeds, V_D, gamma=gamma, path_length={i: 1e9 for i in gamma})
    assert dl["detected"]
    assert abs(dl["time_s"] - 3.0) <= 0.1 + 1e-9  # within one sample of the onset
    assert dl["detected_at_s"] - dl["time_s"] > 2.0


def test_chatter_that_still_progresses_or_ends_is_no_deadlock() -> None:
    creeping = {i: chatter(3.0, 0.1) for i in (1, 2)}  # net 10 % of v_d forward
    assert not detect_deadlock(T, {i: s for i, (s, _) in creeping.items()}, V_D,
                               gamma={i: g for i, (_, g) in creeping.items()})["detected"]
    stuck = {i: chatter(3.0, 0.0) for i in (1, 2)}
    ended = {1: float(stuck[1][1][25]), 2: 1e9}  # vehicle 1 is at its path end by 2.5 s
    assert not detect_deadlock(T, {i: s for i, (s, _) in stuck.items()}, V_D,
                               gamma={i: g for i, (_, g) in stuck.items()},
                               path_length=ended)["detected"]


def test_the_rest_of_a_fleet_stuck_after_one_has_passed_is_a_deadlock() -> None:
    """Vehicle 1 gets through and reaches its path end at 4 s, driving on; vehicles 2 and 3
    stop for good at 3 s (a gridlock at the crossing): a deadlock. With only one vehicle left
    on its path, a stall of that one is not (a deadlock takes two)."""
    speeds = {1: np.full_like(T, V_D), 2: stall(3.0, 10.0), 3: stall(3.0, 10.0)}
    gamma = {i: np.cumsum(speeds[i]) * 0.1 for i in speeds}
    ends = {1: float(gamma[1][40]), 2: 1e9, 3: 1e9}
    dl = detect_deadlock(T, speeds, V_D, gamma=gamma, path_length=ends)
    assert dl["detected"]
    assert abs(dl["time_s"] - 3.0) <= 0.1 + 1e-9  # within one sample of the onset
    ends[3] = float(gamma[3][20])  # vehicle 3 reached its end before it stopped
    assert not detect_deadlock(T, speeds, V_D, gamma=gamma, path_length=ends)["detected"]


def test_virtual_point_distances_leave_out_ticks_an_agent_has_no_record_of() -> None:
    """A killed agent's series is lost with it: its restarted incarnation's first gamma must not
    be carried back over the gap, where it would invent a near miss."""
    from shoal.results.summary.cpf import _min_pair_distance, recorded

    t = np.arange(0.0, 2.0, 0.02)
    t_rec = t[t >= 1.0]  # the restarted incarnation's record only
    mask = recorded(t, t_rec, 0.02)
    assert not mask[t < 1.0 - 1e-9].any() and mask[t >= 1.0].all()
    a = np.zeros((t.size, 2))
    b = np.column_stack([np.where(t < 1.0, 0.1, 5.0), np.zeros(t.size)])  # near only in the gap
    b[~mask] = np.nan
    assert _min_pair_distance({1: a, 2: b}) == 5.0
