"""The fuzzer's payload families (shoal/fleet/fuzz.py): every one is a message decode rejects."""

import numpy as np
import pytest

from proto import DecodeError, Keys, decode
from shoal.fleet.fuzz import FAMILIES, bad_payloads, fleet_targets


@pytest.mark.parametrize("target", fleet_targets(Keys("r"), [1, 2])
                         + fleet_targets(Keys("r"), [1], priorities=True)[3:4],
                         ids=lambda t: t.key)
def test_every_fuzzed_payload_is_rejected_by_decode(target):
    gen = bad_payloads(target.kind, np.random.default_rng(3), target.ident)
    seen = set()
    for _ in range(5 * len(FAMILIES)):
        family, payload = next(gen)
        seen.add(family)
        with pytest.raises(DecodeError):
            decode(payload, target.kind)
    assert seen == set(FAMILIES)


def test_fleet_targets_cover_every_subscribed_key():
    keys = {t.key: t.receivers for t in fleet_targets(Keys("r"), [1, 2, 3])}
    assert keys["shoal/r/vehicle/2/cmd"] == 1  # the world (it forwards the valid ones)
    assert keys["shoal/r/vehicle/2/path"] == 3  # every agent
    assert keys["shoal/r/clock"] == 3  # every agent: the tick's states, targets, detections
    assert keys["shoal/r/world/progress"] == 1  # the supervisor, no priorities to keep
    assert len(keys) == 4 + 2 * 3
    gated = {t.key: t.receivers for t in fleet_targets(Keys("r"), [1, 2, 3], priorities=True)}
    assert gated["shoal/r/world/record"] == 1 and "shoal/r/world/progress" not in gated
