"""A process's per-tick series (shoal/runtime/series.py): the arrays written at exit are the
rows appended, whether the chunks stayed in memory or went to disk, and a long run keeps at
most one chunk of rows in memory."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from shoal.runtime.series import SeriesLog


def rows(n: int, rng: np.random.Generator) -> list[dict]:
    """Rows like an agent's: numbers, a status string, a 2-vector, keys that come late or
    skip ticks, and None values."""
    out = []
    for k in range(n):
        row = {"t": 0.1 * k, "u": [float(rng.normal()), float(rng.normal())],
               "qp_status": "solved" if k % 7 else "fallback",
               "fallback": bool(k % 7 == 0)}
        if k >= 700:  # a key that first appears in a later chunk
            row["v_h_lane"] = float(rng.normal())
        if k % 3 == 0:  # a key present on some ticks only, sometimes None
            row["v_rho"] = None if k % 6 == 0 else float(k)
        out.append(row)
    return out


def expected(rows_: list[dict]) -> dict[str, np.ndarray]:
    """The arrays, built column by column from all rows at once."""
    keys = list(dict.fromkeys(k for r in rows_ for k in r))
    out = {}
    for key in keys:
        vals = [r.get(key) for r in rows_]
        sample = next(v for v in vals if v is not None)
        if isinstance(sample, str):
            out[key] = np.array(["" if v is None else v for v in vals])
        elif isinstance(sample, list):
            out[key] = np.array([[np.nan] * 2 if v is None else v for v in vals], float)
        else:
            out[key] = np.array([np.nan if v is None else float(v) for v in vals])
    return out


@pytest.mark.parametrize("spill", [False, True])
@pytest.mark.parametrize("phase", [0, 97])
def test_arrays_are_the_rows_appended(tmp_path: Path, spill: bool, phase: int) -> None:
    data = rows(1300, np.random.default_rng(0))
    log = SeriesLog(tmp_path / "chunks" if spill else None, chunk_rows=256, phase=phase)
    for r in data:
        log.append(**r)
    first = 256 - phase  # rows of the first chunk
    if spill:  # the full chunks are on disk, the rest still rows
        assert len(list((tmp_path / "chunks").glob("*.npy"))) == 1 + (1300 - first) // 256
    assert len(log.rows) == (1300 - first) % 256
    got, want = log.arrays(), expected(data)
    assert list(got) == list(want)
    for key in want:
        assert got[key].shape == want[key].shape, key
        if want[key].dtype.kind == "U":
            assert (got[key] == want[key]).all(), key
        else:
            np.testing.assert_array_equal(got[key], want[key], err_msg=key)


def test_a_long_run_keeps_at_most_one_chunk_of_rows(tmp_path: Path) -> None:
    log = SeriesLog(tmp_path / "chunks", chunk_rows=100)
    for k in range(10_000):
        log.append(t=0.1 * k, u=[1.0, 0.0])
        assert len(log.rows) < 100
    assert all(isinstance(c, Path) for _, c in log.chunks)
    assert len(log.arrays()["t"]) == 10_000


def test_a_key_that_never_has_a_value_is_nan_throughout() -> None:
    log = SeriesLog(chunk_rows=2)
    for k in range(5):
        log.append(t=float(k), rho=None)
    assert np.isnan(log.arrays()["rho"]).all() and len(log.arrays()["rho"]) == 5
    assert SeriesLog().arrays() == {}


def test_the_processes_of_a_fleet_seal_their_chunks_at_different_ticks() -> None:
    """A fleet ticks together: equal chunks made every agent seal at the same tick (the
    realtime road's late ticks 767-772, 1023-1024, ...). Each ident gets its own phase."""
    from shoal.runtime.series import CHUNK_ROWS, SEAL_STRIDE

    seals = {}
    for ident in range(51):  # the world (0) and 50 agents
        log = SeriesLog(phase=ident * SEAL_STRIDE)
        seals[ident] = []
        for k in range(2 * CHUNK_ROWS):
            log.append(t=float(k))
            if len(log.rows) == 0:
                seals[ident].append(k)
        assert len(log.arrays()["t"]) == 2 * CHUNK_ROWS
    firsts = [ticks[0] for ticks in seals.values()]
    assert len(set(firsts)) == len(firsts)
