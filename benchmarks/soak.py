"""Soak benchmark: realtime fleets for a long wall time, the resident memory (RSS) of every
fleet process, late commands and the recording's size. Prints a table and writes
benchmarks/results/soak.json; every sample is appended to benchmarks/results/soak.samples.jsonl
as it is taken, so an interrupted soak keeps what it measured.

    .venv/bin/python -m benchmarks.soak [--duration 3600] [--scenarios default cmpf_auv]
                                        [--interval 10] [--warmup 120] [--sequential]

Each scenario runs as `shoal run <scenario> --mode realtime --set run.duration=<s>`; the
scenarios run at the same time unless --sequential. Per process (the launcher and its children,
found through /proc): RSS at the first sample after warm-up, at the end and its maximum, and the
growth, the least-squares slope of RSS over wall time after warm-up in MB/h (docs/performance.md
"Soak"). Per run: late commands and command age p99 per vehicle (summary.json `deadline`), the
MCAP's size, its slope in MB/h and its bytes per sim second, whether the run completed, and
`stalled_s`: how long the world was alive with the recording no longer growing (a hung fleet).
`uptime` and `vmstat 5 3` are recorded at the start, the middle and the end: the machine is
shared, and late commands measured under load are an upper bound.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
LATE_PARTS = 6  # the run's late commands counted per sixth (10 min of a 1 h soak)
STARTUP_SLACK_S = 180.0  # wall s a run may take beyond its sim duration before it is stopped


# --- pure: growth of a sampled series -------------------------------------------------------

def growth_per_hour(t_s: np.ndarray, y: np.ndarray) -> float | None:
    """Least-squares slope of y over t (y units per hour); None with fewer than 3 samples."""
    if len(t_s) < 3 or np.ptp(t_s) <= 0:
        return None
    slope = np.polyfit(np.asarray(t_s, float), np.asarray(y, float), 1)[0]
    return float(slope * 3600.0)


def rss_summary(t_s: np.ndarray, rss_mb: np.ndarray, warmup_s: float) -> dict[str, Any]:
    """RSS figures of one process: `start` is the first sample at or after `warmup_s` (the
    first sample when none is), `growth_mb_per_h` the slope over the samples from there on,
    `growth_mb` the rise from `start` to the highest of the later samples, `residual_mb` the
    largest distance of a post-warm-up sample from the fitted line (the allocator's steps)."""
    t_s, rss_mb = np.asarray(t_s, float), np.asarray(rss_mb, float)
    late = t_s >= warmup_s
    if not late.any():
        late = np.ones_like(t_s, bool)
    tl, yl = t_s[late], rss_mb[late]
    slope = growth_per_hour(tl, yl)
    residual = None
    if slope is not None:
        fit = np.polyval(np.polyfit(tl, yl, 1), tl)
        residual = round(float(np.max(np.abs(yl - fit))), 2)
    return {"samples": int(len(t_s)), "rss_first_mb": round(float(rss_mb[0]), 1),
            "rss_start_mb": round(float(yl[0]), 1), "rss_end_mb": round(float(rss_mb[-1]), 1),
            "rss_max_mb": round(float(rss_mb.max()), 1),
            "growth_mb": round(float(yl.max() - yl[0]), 2),
            "growth_mb_per_h": None if slope is None else round(slope, 2),
            "residual_mb": residual, "span_s": round(float(tl[-1] - tl[0]), 1)}


# --- I/O: processes through /proc ----------------------------------------------------------

def _children(pid: int) -> list[int]:
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return []
    out: list[int] = []
    for tid in tids:
        try:
            out += [int(c) for c in Path(f"/proc/{pid}/task/{tid}/children").read_text().split()]
        except OSError:
            pass
    return out


def fleet_pids(launcher: int) -> list[int]:
    """The launcher and every descendant of it (each fleet process is a child in its own
    session, so the process group would miss them; the parent links do not)."""
    out, todo = [], [launcher]
    while todo:
        pid = todo.pop()
        out.append(pid)
        todo += _children(pid)
    return out


def process_name(pid: int) -> str | None:
    """`launcher` for `shoal run`, else the fleet role as the launcher names it (`agent-2`)."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").split("\0")
    except OSError:
        return None
    if "shoal" not in argv:
        return Path(argv[0]).name if argv and argv[0] else None
    rest = argv[argv.index("shoal") + 1:]
    if not rest:
        return None
    if rest[0] == "run":
        return "launcher"
    ident = rest[rest.index("--id") + 1] if "--id" in rest[:-1] else None
    return rest[0] + (f"-{ident}" if ident else "")


MEMORY_FIELDS = {"VmRSS": "rss", "RssAnon": "anon", "RssShmem": "shmem"}


def memory_mb(pid: int) -> dict[str, float] | None:
    """{rss, anon, shmem} of pid in MB (2^20 bytes; None once it is gone): VmRSS, and of it
    the private anonymous pages (RssAnon: the heaps, where a leak grows) and the shared memory
    (RssShmem: Zenoh's shared-memory pool, mapped by the sender and its receivers, each
    counting it in its VmRSS)."""
    out = {}
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            field_name = line.split(":", 1)[0]
            if field_name in MEMORY_FIELDS:
                out[MEMORY_FIELDS[field_name]] = round(int(line.split()[1]) / 1024.0, 2)
    except OSError:
        return None
    return out if "rss" in out else None


def sample_fleet(launcher: int) -> dict[str, dict[str, float]]:
    """{process name: memory_mb} of the launcher's fleet now; a restarted process keeps its
    name (`name@pid` only while two incarnations are alive at once)."""
    out: dict[str, dict[str, float]] = {}
    for pid in fleet_pids(launcher):
        name, mem = process_name(pid), memory_mb(pid)
        if name is None or mem is None:
            continue
        out[name if name not in out else f"{name}@{pid}"] = mem
    return out


def machine_load() -> subprocess.Popen:
    """`uptime; vmstat 5 3` in the background (10 s); .communicate() later."""
    return subprocess.Popen(["sh", "-c", "date -u +%H:%M:%S; uptime; vmstat 5 3"],
                            stdout=subprocess.PIPE, text=True, env={**os.environ, "LC_ALL": "C"})


# --- the growth by design: the per-tick series each process keeps until it exits ----------

def series_bytes_per_tick(scenario: str, ticks: int = 3000) -> dict[str, float]:
    """Bytes that stay allocated per control tick (tracemalloc) in vehicle 1's Agent stepped
    in-process (no Zenoh; its pose moved by its own command, Euler) and in the world's
    SeriesLog row of this fleet; the series are written to series/*.npz at exit, so they grow
    with the run by design."""
    import tracemalloc
    import types
    from collections import Counter

    from agents.process import Agent
    from proto import Keys, VehicleState
    from shoal import scenario as scenario_mod
    from shoal.runtime.series import SeriesLog

    sc = scenario_mod.load(ROOT / "scenarios" / f"{scenario}.toml", features=False)
    spill = Path(tempfile.mkdtemp(prefix="shoal-series-"))  # as a process with a RUN_DIR
    node = types.SimpleNamespace(scenario=sc, incarnation=0, keys=Keys("soak"),
                                 publish=lambda *a, **k: b"", wait_timeouts=Counter(),
                                 series_log=lambda: SeriesLog(spill / "agent"),
                                 stop=types.SimpleNamespace(is_set=lambda: False))
    agent, dt = Agent(node, sc["vehicles"][0]["id"]), 1.0 / sc["run"]["control_rate"]
    pose = np.array(sc["vehicles"][0]["start"], float)

    def steps(k0: int, n: int) -> None:
        nonlocal pose
        for k in range(k0, k0 + n):
            agent.step(VehicleState(id=agent.vid, tick=k, t=k * dt, pose=pose.tolist(),
                                    vel=agent.last_u.tolist()))
            v, w = agent.last_u
            pose = pose + dt * np.array([v * np.cos(pose[2]), v * np.sin(pose[2]), w])

    def retained(run: Any) -> float:
        tracemalloc.start()
        try:
            before = tracemalloc.take_snapshot()
            run()
            after = tracemalloc.take_snapshot()
        finally:
            tracemalloc.stop()
        return sum(d.size_diff for d in after.compare_to(before, "filename")) / ticks

    steps(0, 100)  # the controller's first-step allocations are not per tick
    x, log = np.zeros((len(sc["vehicles"]), 5)), SeriesLog(spill / "world")
    world_row = lambda: [log.append(t=k * dt, pose=x[:, :3].ravel().copy(),  # noqa: E731
                                    vel=x[:, 3:5].ravel().copy()) for k in range(ticks)]
    try:
        return {"agent": round(retained(lambda: steps(100, ticks))),
                "world": round(retained(world_row))}
    finally:
        shutil.rmtree(spill, ignore_errors=True)


def late_by_part(mcap: Path, dt: float, ticks: int, parts: int) -> dict[str, list[int]]:
    """Per vehicle, the ticks 0..ticks-1 whose Command is not in that tick's TickRecord,
    counted per 1/parts of the run: where in the run the late commands were. A record k holds
    Clock k and the Commands the world received until it applied tick k's, so a Command for k
    in a later record came late, and a tick no Command answered (an agent that skipped it for
    a newer Clock) is late too: the world's late count as the recording shows it."""
    from mcap.reader import make_reader

    from proto import Command, DecodeError, decode

    on_time: dict[int, np.ndarray] = {}
    with open(mcap, "rb") as fh:
        for _schema, channel, message in make_reader(fh).iter_messages():
            if channel.message_encoding != "msgpack" or not channel.topic.endswith("/cmd"):
                continue
            try:
                cmd = decode(message.data, Command)
            except DecodeError:
                continue
            ok = on_time.setdefault(cmd.id, np.zeros(ticks, bool))
            if cmd.tick < ticks and round(message.log_time * 1e-9 / dt) == cmd.tick:
                ok[cmd.tick] = True
    edges = np.linspace(0, ticks, parts + 1).round().astype(int)
    return {str(vid): [int((~ok[a:b]).sum()) for a, b in zip(edges[:-1], edges[1:],
                                                              strict=True)]
            for vid, ok in sorted(on_time.items())}


# --- one soak run --------------------------------------------------------------------------

@dataclass
class Soak:
    scenario: str
    duration: float
    out: Path
    proc: subprocess.Popen | None = None
    t0: float = 0.0
    # (wall s since launch, {process: memory_mb}, MCAP bytes)
    samples: list[tuple[float, dict[str, dict[str, float]], int | None]] = \
        field(default_factory=list)
    stopped: str | None = None  # why the benchmark stopped it (timeout, interrupt)
    wall_s: float | None = None  # launch to exit, seen within 0.5 s

    def start(self) -> None:
        scenario = ROOT / "scenarios" / f"{self.scenario}.toml"
        args = [sys.executable, "-m", "shoal", "run", str(scenario), "--mode", "realtime",
                "--set", f"run.duration={self.duration}", "--out", str(self.out), "--quiet"]
        self.log = open(self.out.parent / f"{self.out.name}.launcher.log", "w")  # noqa: SIM115
        self.proc = subprocess.Popen(args, cwd=ROOT, stdout=self.log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL)
        self.t0 = time.monotonic()

    @property
    def running(self) -> bool:
        if self.proc is None:
            return False
        if self.proc.poll() is None:
            return True
        if self.wall_s is None:
            self.wall_s = time.monotonic() - self.t0
        return False

    def sample(self) -> dict[str, Any] | None:
        if not self.running:
            return None
        t = time.monotonic() - self.t0
        rss = sample_fleet(self.proc.pid)
        mcap = self.out / "run.mcap"
        size = mcap.stat().st_size if mcap.exists() else None
        self.samples.append((t, rss, size))
        return {"scenario": self.scenario, "t_s": round(t, 2), "memory_mb": rss,
                "mcap_bytes": size, "load1": os.getloadavg()[0]}

    def overdue(self) -> bool:
        return self.running and time.monotonic() - self.t0 > self.duration + STARTUP_SLACK_S

    def stop(self, why: str) -> None:
        if self.running:
            self.stopped = why
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()

    def late_parts(self, sim_s: float) -> dict[str, Any] | None:
        """late_by_part over LATE_PARTS parts of the run (None without a readable MCAP)."""
        rate = _control_rate(self.out)
        try:
            counts = late_by_part(self.out / "run.mcap", 1.0 / rate, round(sim_s * rate),
                                  LATE_PARTS)
        except Exception as exc:  # an unfinished recording: the summary's totals still hold
            return {"error": f"{type(exc).__name__}: {exc}"}
        return {"parts": LATE_PARTS, "part_s": round(sim_s / LATE_PARTS, 1), "late": counts}

    def run_phase(self) -> list[tuple[float, dict[str, dict[str, float]], int | None]]:
        """The samples up to the last one with the world alive: after it the launcher builds
        the summary, which is no growth of the run."""
        with_world = [i for i, (_, rss, _) in enumerate(self.samples) if "world" in rss]
        run = self.samples[:with_world[-1] + 1] if with_world else self.samples
        last = self.last_growth(run)
        return run if last is None else run[:last + 1]

    @staticmethod
    def last_growth(run: list[tuple[float, Any, int | None]]) -> int | None:
        """Index of the last sample at which the recording had grown: a fleet whose world is
        alive but whose recording stands still is not running (a stall), and memory that
        stands still then is no sign of a bounded heap."""
        grew = [i for i in range(1, len(run)) if run[i][2] and run[i][2] != run[i - 1][2]]
        return grew[-1] if grew else None

    def stall_s(self) -> float:
        """Wall s from the recording's last growth to the world's last sample (0: none)."""
        with_world = [x for x in self.samples if "world" in x[1]]
        last = self.last_growth(with_world)
        return 0.0 if last is None else round(with_world[-1][0] - with_world[last][0], 1)

    def report(self, warmup_s: float) -> dict[str, Any]:
        run = self.run_phase()
        names = sorted({n for _, rss, _ in self.samples for n in rss})
        procs = {}
        for n in names:
            pts = [(t, rss[n]) for t, rss, _ in run if n in rss]
            if not pts:
                continue
            t = np.array([p[0] for p in pts])
            procs[n] = rss_summary(t, np.array([p[1]["rss"] for p in pts]), warmup_s)
            anon = rss_summary(t, np.array([p[1].get("anon", np.nan) for p in pts]), warmup_s)
            procs[n].update({f"anon_{k[4:] if k.startswith('rss_') else k}": v
                             for k, v in anon.items() if k not in ("samples", "span_s")})
            procs[n]["shmem_end_mb"] = pts[-1][1].get("shmem")
            procs[n]["rss_max_incl_stop_mb"] = max(rss[n]["rss"] for _, rss, _ in self.samples
                                                   if n in rss)
        summary = None
        try:
            summary = json.loads((self.out / "summary.json").read_text())
        except (OSError, ValueError):
            pass
        mcap = self.out / "run.mcap"
        size = mcap.stat().st_size if mcap.exists() else None
        sizes = [(t, s) for t, _, s in run if s is not None and t >= warmup_s]
        mcap_slope = growth_per_hour(np.array([p[0] for p in sizes]),
                                     np.array([p[1] for p in sizes]) / 1e6) if sizes else None
        wall = self.wall_s if self.wall_s is not None else time.monotonic() - self.t0
        out: dict[str, Any] = {
            "scenario": self.scenario, "duration_s": self.duration,
            "exit_code": None if self.proc is None else self.proc.returncode,
            "stopped_by_benchmark": self.stopped, "wall_s": round(wall, 1),
            "processes": procs, "mcap_bytes": size, "stalled_s": self.stall_s(),
            "mcap_growth_mb_per_h": None if mcap_slope is None else round(mcap_slope, 2)}
        if self.proc is None:  # rebuilt from a samples file: no summary
            return out
        if summary is not None:
            d = summary["deadline"]
            sim = summary["sim_time_s"]
            out.update(completed=self.proc.returncode == 0 and sim >= self.duration - 1e-6,
                       sim_time_s=sim, speed_ratio=summary.get("speed_ratio"),
                       late_commands=d["late_commands"],
                       late_commands_total=d["late_commands_total"],
                       ticks=round(sim * _control_rate(self.out)),
                       command_age_p99_ms=d["command_age_p99_ms"],
                       command_age_max_ms=d["command_age_max_ms"],
                       world_overruns=d["world_overruns"],
                       mcap_bytes_per_sim_s=round(size / sim) if size and sim else None,
                       late_by_part=self.late_parts(sim),
                       exit_codes={f"{p['role']}" + (f"-{p['id']}" if p["id"] else ""):
                                   p["exit_code"] for p in summary["processes"]})
        else:
            out.update(completed=False)
        return out


def _control_rate_of(scenario: str) -> float:
    from shoal import scenario as scenario_mod

    sc = scenario_mod.load(ROOT / "scenarios" / f"{scenario}.toml", features=False)
    return float(sc["run"]["control_rate"])


def _control_rate(run_dir: Path) -> float:
    import tomllib

    try:
        return float(tomllib.loads((run_dir / "scenario.toml").read_text())["run"]
                     ["control_rate"])
    except (OSError, KeyError, ValueError):
        return float("nan")


def run_soaks(soaks: list[Soak], interval: float, samples_file: Path, sequential: bool,
              loads: dict[str, str]) -> None:
    """Start the soaks (all at once, or one after the other), sample every `interval` s until
    each ends, append every sample to `samples_file`; `uptime; vmstat` at start, middle, end."""
    groups = [[s] for s in soaks] if sequential else [soaks]
    with open(samples_file, "a") as fh:
        for gi, group in enumerate(groups):
            pending = {"start": machine_load()}
            for s in group:
                s.start()
            mid_at = time.monotonic() + max(s.duration for s in group) / 2
            try:
                while any(s.running for s in group):
                    for s in group:
                        row = s.sample()
                        if row is not None:
                            fh.write(json.dumps(row) + "\n")
                            fh.flush()
                        if s.overdue():
                            s.stop("timeout")
                    if "middle" not in pending and time.monotonic() >= mid_at:
                        pending["middle"] = machine_load()
                    _wait_any(group, interval)
            except KeyboardInterrupt:
                for s in group:
                    s.stop("interrupted")
                raise
            finally:
                pending["end"] = machine_load()
                for label, p in pending.items():
                    text = p.communicate()[0]
                    key = label if len(groups) == 1 else f"{groups[gi][0].scenario} {label}"
                    loads[key] = text
                    fh.write(json.dumps({"load": key, "text": text}) + "\n")
                    fh.flush()


def _wait_any(group: list[Soak], interval: float) -> None:
    """Sleep until the next sample time, returning early when a run ends (its end time)."""
    deadline = time.monotonic() + interval
    while time.monotonic() < deadline:
        if not [s for s in group if s.running]:  # (every run polled: its end time noted)
            return
        time.sleep(min(0.5, max(0.0, deadline - time.monotonic())))


def table(reports: list[dict[str, Any]]) -> str:
    cols = ["rss_start_mb", "rss_end_mb", "rss_max_mb", "growth_mb_per_h", "anon_start_mb",
            "anon_end_mb", "anon_growth_mb_per_h", "anon_residual_mb", "shmem_end_mb"]
    lines = [" | ".join(["scenario", "process", *cols])]
    for r in reports:
        for name, p in r["processes"].items():
            lines.append(" | ".join(str(v) for v in [r["scenario"], name,
                                                     *(p.get(c) for c in cols)]))
    lines.append("")
    cols = ["scenario", "completed", "wall_s", "stalled_s", "sim_time_s", "late_commands",
            "command_age_p99_ms", "world_overruns", "mcap_MB", "mcap_MB_per_h",
            "mcap_B_per_sim_s"]
    lines.append(" | ".join(cols))
    for r in reports:
        mb = None if r.get("mcap_bytes") is None else round(r["mcap_bytes"] / 1e6, 1)
        lines.append(" | ".join(str(v) for v in [
            r["scenario"], r["completed"], r["wall_s"], r.get("stalled_s"), r.get("sim_time_s"),
            r.get("late_commands"), r.get("command_age_p99_ms"), r.get("world_overruns"), mb,
            r.get("mcap_growth_mb_per_h"), r.get("mcap_bytes_per_sim_s")]))
    for r in reports:
        parts = r.get("late_by_part") or {}
        if "late" in parts:
            lines.append(f"{r['scenario']}: late commands per {parts['part_s']} s of the run: "
                         + "; ".join(f"vehicle {v}: {c}" for v, c in parts["late"].items()))
    return "\n".join(lines)


def from_samples(path: Path) -> list[Soak]:
    """The soaks of a samples file (an interrupted or still running soak): RSS and MCAP size
    only, no summary."""
    soaks: dict[str, Soak] = {}
    for line in path.read_text().splitlines():
        try:
            row = json.loads(line)
        except ValueError:
            continue  # a line being written
        if "scenario" in row:
            s = soaks.setdefault(row["scenario"], Soak(row["scenario"], float("nan"),
                                                      Path("/nonexistent")))
            s.samples.append((row["t_s"], row["memory_mb"], row["mcap_bytes"]))
            s.wall_s = row["t_s"]
    return list(soaks.values())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=3600.0, help="sim s per run (realtime: "
                    "about as many wall s)")
    ap.add_argument("--scenarios", nargs="+", default=["default", "cmpf_auv"])
    ap.add_argument("--interval", type=float, default=10.0, help="wall s between samples")
    ap.add_argument("--warmup", type=float, default=120.0,
                    help="wall s after the launch excluded from the growth fit")
    ap.add_argument("--sequential", action="store_true", help="one scenario after the other")
    ap.add_argument("--out", type=Path, default=RESULTS / "soak.json")
    ap.add_argument("--keep", type=Path, help="keep the run dirs here (default: a temp dir)")
    ap.add_argument("--from-samples", type=Path, metavar="JSONL",
                    help="only print the table of a samples file (a partial soak)")
    ap.add_argument("--series-bytes", action="store_true",
                    help="only print the bytes per tick the agents' and the world's series keep")
    args = ap.parse_args()
    if args.series_bytes:
        for name in args.scenarios:
            b = series_bytes_per_tick(name)
            rate = _control_rate_of(name)
            print(f"{name}: " + ", ".join(f"{k} {v} B/tick = {v * rate * 3600 / 2**20:.1f} "
                                          f"MiB/h at {rate:g} Hz" for k, v in b.items()))
        return 0
    if args.from_samples:
        print(table([{**s.report(args.warmup), "completed": None} for s in
                     from_samples(args.from_samples)]))
        return 0
    for name in args.scenarios:
        if not (ROOT / "scenarios" / f"{name}.toml").is_file():
            ap.error(f"no scenario {name!r} in {ROOT / 'scenarios'}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    samples_file = args.out.with_suffix(".samples.jsonl")
    samples_file.write_text("")
    loads: dict[str, str] = {}
    with tempfile.TemporaryDirectory(prefix="soak-") as tmp:
        base = args.keep or Path(tmp)
        base.mkdir(parents=True, exist_ok=True)
        soaks = [Soak(n, args.duration, base / n) for n in args.scenarios]
        interrupted = False
        try:
            run_soaks(soaks, args.interval, samples_file, args.sequential, loads)
        except KeyboardInterrupt:
            interrupted = True
        reports = [s.report(args.warmup) for s in soaks]
    for text in loads.values():
        print(text.rstrip())
    print(table(reports))
    args.out.write_text(json.dumps({"duration_s": args.duration, "interval_s": args.interval,
                                    "warmup_s": args.warmup, "sequential": args.sequential,
                                    "interrupted": interrupted, "load": loads,
                                    "runs": reports}, indent=2))
    print(f"written {args.out} (samples: {samples_file})")
    return 0 if all(r["completed"] for r in reports) else 1


if __name__ == "__main__":
    sys.exit(main())
