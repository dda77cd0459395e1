"""Fleets a test started are stopped when it ends, passed or failed: a failing test must not
leave a fleet running for the rest of the suite (it once did, for 40 minutes)."""

import pytest
from fleet import STARTED, reap


@pytest.fixture(autouse=True)
def _reap_fleets():
    yield
    while STARTED:
        proc, out = STARTED.pop()
        reap(proc, out)
