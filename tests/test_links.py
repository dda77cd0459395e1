"""Loss and latency emulation: rates match parameters, seeded runs repeat, bursts have the
expected mean length, the scenario keys validate."""

from __future__ import annotations

import numpy as np
import pytest

from shoal.errors import ScenarioError
from shoal.net import LinkModel, links_from_scenario
from shoal.scenario import SECTIONS, apply_set, resolve

N = 20000


def config(**network):
    return links_from_scenario({"network": network})


def drops(link: LinkModel, n: int = N, **kw) -> np.ndarray:
    return np.array([link.deliver(float(k), **kw) is None for k in range(n)])


def bursts(lost: np.ndarray) -> np.ndarray:
    edges = np.diff(np.concatenate([[0], lost.astype(int), [0]]))
    return np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)


def binomial_tol(p: float, n: int = N) -> float:
    return 4 * np.sqrt(p * (1 - p) / n)  # 4 standard deviations of the empirical rate


def test_no_loss_by_default_and_counters_add_up():
    link = LinkModel(config(), 0, "vehicle1->vehicle2")
    assert not drops(link, 100).any()
    assert link.counters() == {"sent": 100, "delivered": 100, "dropped": 0}


def test_bernoulli_rate_matches_p():
    link = LinkModel(config(loss={"model": "bernoulli", "p": 0.3}), 7, "a->b")
    lost = drops(link)
    assert lost.mean() == pytest.approx(0.3, abs=binomial_tol(0.3))
    assert link.dropped == lost.sum() and link.sent == N


def test_same_seed_and_link_repeat_other_seed_or_link_differ():
    cfg = config(loss={"model": "bernoulli", "p": 0.3})
    a = drops(LinkModel(cfg, 7, "a->b"), 500)
    assert np.array_equal(a, drops(LinkModel(cfg, 7, "a->b"), 500))
    assert not np.array_equal(a, drops(LinkModel(cfg, 8, "a->b"), 500))
    assert not np.array_equal(a, drops(LinkModel(cfg, 7, "b->a"), 500))


def test_gilbert_elliott_rate_and_mean_burst_length():
    link = LinkModel(config(loss={"model": "gilbert_elliott", "rate": 0.3, "burst": 5.0}), 3,
                     "target->vehicle1")
    lost = drops(link, 100000)
    assert lost.mean() == pytest.approx(0.3, abs=0.02)
    assert bursts(lost).mean() == pytest.approx(5.0, rel=0.1)
    # Bernoulli at the same rate has bursts of 1 / (1 - p) = 1.43 messages on average.
    bern = drops(LinkModel(config(loss={"model": "bernoulli", "p": 0.3}), 3, "x"), 100000)
    assert bursts(bern).mean() == pytest.approx(1 / 0.7, rel=0.05)


def test_gilbert_elliott_transition_form():
    cfg = config(loss={"model": "gilbert_elliott", "p_gb": 0.05, "p_bg": 0.25,
                       "loss_good": 0.0, "loss_bad": 0.8})
    lost = drops(LinkModel(cfg, 1, "a->b"), 100000)
    expected = 0.05 / 0.3 * 0.8
    assert lost.mean() == pytest.approx(expected, abs=0.02)


def test_distance_loss_grows_away_from_the_router():
    cfg = config(loss={"model": "distance", "router": [100.0, 0.0], "d0": 50.0, "d1": 150.0,
                       "p_max": 1.0})
    near = drops(LinkModel(cfg, 0, "a"), 2000, rx_pos=np.array([110.0, 0.0]),
                 tx_pos=np.array([100.0, 30.0]))
    mid = drops(LinkModel(cfg, 0, "a"), N, rx_pos=np.array([0.0, 0.0]), tx_pos=None)
    far = drops(LinkModel(cfg, 0, "a"), 2000, rx_pos=np.array([-100.0, 0.0]), tx_pos=None)
    assert not near.any()
    assert mid.mean() == pytest.approx(0.5, abs=binomial_tol(0.5))  # 100 m: half way up
    assert far.all()


def test_latency_and_jitter_bound_the_delivery_time():
    link = LinkModel(config(latency=0.2, jitter=0.1), 0, "a")
    delays = np.array([link.deliver(10.0 * k) - 10.0 * k for k in range(2000)])
    assert delays.min() >= 0.2 and delays.max() <= 0.3
    assert delays.mean() == pytest.approx(0.25, abs=0.005)


def test_override_interval_drops_only_matching_links_in_its_window():
    cfg = config(overrides=[{"start": 30.0, "end": 60.0, "links": ["target*"],
                             "loss": {"model": "bernoulli", "p": 1.0}}])
    tgt, veh = LinkModel(cfg, 0, "target->vehicle1"), LinkModel(cfg, 0, "vehicle2->vehicle1")
    got = [tgt.deliver(float(t)) is None for t in range(90)]
    assert got == [30 <= t < 60 for t in range(90)]
    assert not any(veh.deliver(float(t)) is None for t in range(90))


def test_set_network_loss_resolves_and_validates():
    data = {"vehicles": [{"id": 1, "start": [0, 0]}]}
    apply_set(data, 'network.loss={model="bernoulli", p=0.3}')
    scenario = resolve(data, "t")
    assert links_from_scenario(scenario)["loss"] == {"model": "bernoulli", "p": 0.3}
    assert SECTIONS["network"]["loss"] == {"model": "none"}  # default untouched


@pytest.mark.parametrize("network, key", [
    ({"loss": {"model": "carrier-pigeon"}}, "network.loss.model"),
    ({"loss": {"model": "bernoulli", "p": 1.5}}, "network.loss.p"),
    ({"loss": {"model": "bernoulli", "q": 0.1}}, "network.loss.q"),
    ({"loss": "bernoulli"}, "network.loss"),
    ({"loss": {"model": "gilbert_elliott", "rate": 0.3}}, "network.loss"),
    ({"loss": {"model": "gilbert_elliott", "rate": 0.3, "p_gb": 0.1}}, "network.loss"),
    ({"loss": {"model": "distance", "d0": 100.0, "d1": 50.0}}, "network.loss.d1"),
    ({"latency": -0.1}, "network.latency"),
    ({"jitter": "lots"}, "network.jitter"),
    ({"overrides": [{"start": 10.0, "end": 5.0}]}, "network.overrides[0].end"),
    ({"overrides": [{"start": 1.0, "links": "target"}]}, "network.overrides[0].links"),
])
def test_bad_network_keys_are_scenario_errors(network, key):
    with pytest.raises(ScenarioError) as exc:
        config(**network)
    assert exc.value.key == key
