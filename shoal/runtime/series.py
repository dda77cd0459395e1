"""A process's per-tick series (`series/<name>.npz` in RUN_DIR), kept bounded over a long run.

A row is a dict of numbers, strings or fixed-width vectors, one per control tick. Rows stay
dicts only until CHUNK_ROWS of them have come; then they become one numpy column per key and,
when the log has a spill directory (a process with a RUN_DIR), are written there and leave
memory. So a process holds at most one chunk of rows however long it runs, and the garbage
collector, whose full collections hold the main loop for a time linear in the objects it
tracks, tracks no old rows (docs/performance.md "Soak"). At exit `arrays()` joins the chunks.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

# rows per chunk: 26 s at 10 Hz, 2.6 s at 100 Hz; turning 256 rows of a 31-key agent row into
# columns and writing them takes about 1 ms on the main loop, after the tick's command went
# out (docs/performance.md "Soak")
CHUNK_ROWS = 256
# A fleet's processes tick together, so with equal chunks every agent (and the world) sealed
# at the same tick: in realtime road_3way_6 the ticks 767-772, 1023-1024, 1280 and 1535-1541
# were late for most vehicles at once (about a third of one run's late commands). Each process
# seals at its own phase instead: the first chunk is (ident x SEAL_STRIDE) mod CHUNK_ROWS rows
# shorter; 97 is odd, so idents 0..255 get 256 distinct phases (docs/performance.md, "Which
# ticks are late").
SEAL_STRIDE = 97

Kind = tuple[str, int]  # ("num", 0), ("str", 0) or ("vec", width)


def _kind(sample: Any) -> Kind:
    if isinstance(sample, str):
        return ("str", 0)
    if isinstance(sample, (list, tuple, np.ndarray)):
        return ("vec", len(sample))
    return ("num", 0)


def _column(vals: list[Any], kind: Kind) -> np.ndarray:
    """One key's values of a chunk; None becomes "" (strings) or NaN (numbers, vectors)."""
    name, width = kind
    if name == "str":
        return np.array(["" if v is None else v for v in vals])
    if name == "vec":
        if any(v is None for v in vals):
            vals = [np.full(width, np.nan) if v is None else v for v in vals]
        return np.array(vals, float).reshape(len(vals), width)
    return np.array(vals, float)  # None becomes NaN, a bool 0.0 or 1.0


def _missing(kind: Kind, n: int) -> np.ndarray:
    """The column of a chunk in which a key never had a value."""
    name, width = kind
    if name == "str":
        return np.full(n, "")
    return np.full((n, width), np.nan) if name == "vec" else np.full(n, np.nan)


class SeriesLog:
    """Append-only per-tick records, one array per key at exit; `spill_dir`: where full
    chunks go (None: they stay in memory, as numpy columns); `phase`: the first chunk is
    `phase` rows shorter (mod `chunk_rows`), so that processes seal at different ticks."""

    def __init__(self, spill_dir: Path | None = None, chunk_rows: int = CHUNK_ROWS,
                 phase: int = 0) -> None:
        self.spill_dir, self.chunk_rows = spill_dir, chunk_rows
        self.seal_at = chunk_rows - phase % chunk_rows  # rows of the first chunk
        self.rows: list[dict[str, Any]] = []
        self.keys: dict[str, Kind | None] = {}  # every key in order of first appearance
        self.chunks: list[tuple[int, dict[str, np.ndarray] | Path]] = []  # (rows, columns)

    def append(self, **row: Any) -> None:
        self.rows.append(row)
        if len(self.rows) >= self.seal_at:
            self.seal_at = self.chunk_rows
            self._seal()

    def _seal(self) -> None:
        rows, self.rows = self.rows, []
        if not rows:
            return
        cols: dict[str, np.ndarray] = {}
        for key in dict.fromkeys(k for r in rows for k in r):
            vals = [r.get(key) for r in rows]
            sample = next((v for v in vals if v is not None), None)
            if self.keys.get(key) is None:
                self.keys[key] = None if sample is None else _kind(sample)
            if sample is not None:  # a chunk without a value of the key stores nothing
                cols[key] = _column(vals, self.keys[key])
        if self.spill_dir is None:
            self.chunks.append((len(rows), cols))
            return
        self.spill_dir.mkdir(parents=True, exist_ok=True)
        path = self.spill_dir / f"{len(self.chunks):06d}.npy"
        with open(path, "wb") as fh:  # the chunk's keys, then their columns in that order
            np.save(fh, np.array(list(cols)))
            for col in cols.values():
                np.save(fh, col)
        self.chunks.append((len(rows), path))

    def arrays(self) -> dict[str, np.ndarray]:
        """Every key's series over all rows; a key without any value is NaN throughout."""
        self._seal()
        parts = []
        for n, cols in self.chunks:
            if isinstance(cols, Path):
                with open(cols, "rb") as fh:
                    cols = {str(key): np.load(fh) for key in np.load(fh)}
            parts.append((n, cols))
        return {key: np.concatenate([cols[key] if key in cols
                                     else _missing(kind or ("num", 0), n)
                                     for n, cols in parts])
                for key, kind in self.keys.items()} if parts else {}
