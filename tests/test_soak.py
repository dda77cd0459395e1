"""A small soak through real processes: the default scenario in realtime for 100 s of sim time,
the resident memory of every fleet process sampled while it runs. The run completes; after the
warm-up no process grows beyond the in-memory series it keeps by design; late commands stay
within their bound; the recording holds every tick and grows linearly with time. Bounds and
their derivations: docs/performance.md, "Soak"; the 1 h version is `benchmarks.soak`."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest
from fleet import ROOT, SCENARIOS, FleetRun, reap, start_fleet

from shoal.results.recording import load_recording

sys.path.insert(0, str(ROOT))  # benchmarks/ is not an installed package
from benchmarks.soak import growth_per_hour, rss_summary, sample_fleet  # noqa: E402

SIM_S = 100.0  # sim s (realtime: about as many wall s), 1000 control ticks at 10 Hz
SAMPLE_S = 2.0  # wall s between samples: 35+ samples after the warm-up
WARMUP_S = 30.0  # wall s from the launch: start-up, imports, the recorder's first chunks
GROWTH_MIB_PER_H = 5.0  # the 1 h soak's fastest: the recorder's chunk index, 2.86 MiB/h
STEP_MIB = 2.0  # allocator steps one sample can show (pymalloc arenas, heap top)
# Zenoh's shared memory: its 16 MiB pool, a 1.25 MiB segment, 12 KiB per peer (17.4 measured)
ZENOH_SHM_MIB = 18.0
SHM_ANON_MIB = 10.0  # once, the private memory that comes with that pool (world: 9.2 MiB)
LATE_FRACTION = 0.01  # late commands per vehicle, of its ticks
RUN_SLACK_S = 90.0  # wall s beyond SIM_S before the run counts as hung (start-up, summary)
FLEET = {"launcher", "world", "recorder", "supervisor", "agent-1", "agent-2", "agent-3"}


Sample = tuple[float, dict[str, dict[str, float]], int | None]


def soak(out) -> tuple[subprocess.CompletedProcess, list[Sample]]:
    """Start the default scenario in realtime and sample it until `shoal run` ends: the
    finished process, and (wall s since launch, {process: {rss, anon, shmem} MiB}, MCAP bytes)
    per sample."""
    proc = start_fleet(out, str(SCENARIOS / "default.toml"), "--mode", "realtime",
                       "--set", f"run.duration={SIM_S}")
    t0, samples = time.monotonic(), []
    try:
        while True:
            rss = sample_fleet(proc.pid)
            mcap = out / "run.mcap"
            size = mcap.stat().st_size if mcap.exists() else None
            samples.append((time.monotonic() - t0, rss, size))
            assert time.monotonic() - t0 < SIM_S + RUN_SLACK_S, "the run did not end"
            try:  # the sampling period, ended early by the launcher's exit
                stdout, stderr = proc.communicate(timeout=SAMPLE_S)
                break
            except subprocess.TimeoutExpired:
                pass
    except BaseException:
        reap(proc, out)
        raise
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr), samples


@pytest.mark.e2e
def test_small_soak_keeps_memory_deadlines_and_recording(tmp_path):
    out = tmp_path / "run"
    proc, samples = soak(out)
    assert proc.returncode == 0, proc.stderr
    s = FleetRun(proc, out).summary
    assert s["sim_time_s"] == pytest.approx(SIM_S)
    assert all(p["exit_code"] == 0 for p in s["processes"])

    # every process sampled through the run (the world's samples: the run proper)
    run = samples[:max(i for i, (_, rss, _) in enumerate(samples) if "world" in rss) + 1]
    late_run = [x for x in run if x[0] >= WARMUP_S]
    assert len(late_run) >= 0.5 * (SIM_S - WARMUP_S) / SAMPLE_S
    assert all(FLEET <= set(rss) for _, rss, _ in late_run), [set(r) for _, r, _ in late_run]

    for name in sorted(FLEET):
        t = np.array([x[0] for x in run if name in x[1]])
        mem = [x[1][name] for x in run if name in x[1]]
        # growth of the private heap pages; VmRSS also counts library pages paged in late
        # and Zenoh's shared-memory pool, which its shmem bounds
        anon = rss_summary(t, np.array([m["anon"] for m in mem]), WARMUP_S)
        shmem = [m["shmem"] for m, ti in zip(mem, t, strict=True) if ti >= WARMUP_S]
        shm_opened = max(shmem) - shmem[0] > STEP_MIB  # Zenoh's pool came in the window
        bound = GROWTH_MIB_PER_H * anon["span_s"] / 3600 + STEP_MIB + SHM_ANON_MIB * shm_opened
        assert anon["growth_mb"] <= bound, (name, anon, bound)
        assert max(m["shmem"] for m in mem) <= ZENOH_SHM_MIB, (name, mem[-1])
        # the peak each process reports in the summary is the one sampled, or above it
        peak = s["memory"]["max_rss_mb"].get(name)
        if peak is not None:
            assert peak >= max(m["rss"] for m in mem) - 0.1, (name, peak, mem[-1])

    ticks = round(SIM_S * 10)
    for vid, late in s["deadline"]["late_commands"].items():
        assert late <= LATE_FRACTION * ticks, (vid, s["deadline"])

    # the recording: every tick of every vehicle, growing linearly (chunk by chunk) with time
    rec = load_recording(out)
    assert not rec.truncated
    assert {v: len(st.t) for v, st in rec.states.items()} == {v: ticks + 1 for v in (1, 2, 3)}
    sizes = [(t, b) for t, _, b in late_run if b]
    tt, bb = np.array([p[0] for p in sizes]), np.array([p[1] for p in sizes], float)
    slope_per_s = growth_per_hour(tt, bb) / 3600
    step = np.max(np.diff(bb))  # one chunk, the file's unit of growth
    residual = np.max(np.abs(bb - np.polyval(np.polyfit(tt, bb, 1), tt)))
    assert residual <= step, (residual, step)
    # at its in-run rate, the whole run is the file (header, warm-up and index: one chunk each)
    final = (out / "run.mcap").stat().st_size
    assert abs(final - slope_per_s * SIM_S) <= 3 * step, (final, slope_per_s, step)
