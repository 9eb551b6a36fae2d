"""Lockstep speed of `hil run` (all four services as processes) beside the Zenoh floor.

    python -m benchmarks.lockstep_speed [--duration-s 40] [--runs 3] [--loop-link router --loop-link peer]
    python -m benchmarks.lockstep_speed --hours 1 --runs 0       (the long-run stability figure only)

Prints numbers, asserts nothing. For each link layout of `hil run --loop-link` (router: every
service a client of the router; peer: plant <-> controller also peer to peer; mesh: every service
a peer of every other) it measures, in the same run and the same topology, the bare two-process
ping-pong floor (benchmarks.zenoh_floor: "router" for the router layout, "peer" for the loop's
direct hop otherwise) and `hil run paper-c --mode lockstep`,
and prints ticks/s, the floor's round trips/s and their ratio (issue target: >= 0.70).
Runs alternate floor / session, so slow drift of a shared machine hits both alike.

--hours H runs one session of H hours of simulated time and prints the tick rate over its first
and its last simulated minute (target: within 5 %), from the plant's progress reports (2 Hz,
session time vs this process's clock), the drift (a line fitted through every minute's rate, and
the last five minutes against the first five), every process's CPU per tick over the first and the
last five minutes (which process a drift comes from), and resident memory (RSS) sampled from /proc
along the run.
"""
from __future__ import annotations

import argparse
import os
import re
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

import hil.session.run as rs
from benchmarks.proc import children_of, cpu_s, rss_kib
from benchmarks.zenoh_floor import cores, measure_floor

FLOOR_FOR_LINK = {"router": "router", "peer": "peer", "mesh": "peer"}  # the floor of the loop's hop
SCENARIO = "paper-c"


def per_tick_us(cpu_from_s: dict[str, float], cpu_to_s: dict[str, float], ticks: float) -> dict[str, float]:
    """Each process's CPU microseconds per tick between two readings, and their total."""
    if not ticks:
        return {}
    per = {name: (cpu_to_s[name] - cpu_from_s[name]) / ticks * 1e6 for name in cpu_to_s if name in cpu_from_s}
    per["total"] = sum(per.values())
    return per


class SessionProbe:
    """Captures the runner's lines (progress, pids) with this process's clock; samples the recorder's RSS,
    and every process's CPU time when the run starts and ends (`cpu_per_tick_us`)."""

    def __init__(self, rss_period_s: float = 5.0):
        self.progress: list[tuple[float, float]] = []  # (monotonic s, session t s)
        self.rss_kib: list[tuple[float, int]] = []  # (monotonic s, VmRSS KiB)
        self.recorder_pid: int | None = None
        self.pids: dict[str, int] = {}  # process name -> pid (the services, the router)
        self.rss_all: dict[str, list[int]] = {}  # process name -> VmRSS KiB samples (growth per tick shows here)
        self.cpu_start: dict[str, float] = {}
        self.cpu_end: dict[str, float] = {}
        self.cpu_along: list[tuple[float, dict[str, float]]] = []  # (session t s, process -> CPU s), sampled
        self._stop = threading.Event()
        self._period = rss_period_s
        self._sampler = threading.Thread(target=self._sample, daemon=True)

    def say(self, line: str) -> None:
        now = time.monotonic()
        m = re.match(r"progress t=([0-9.]+)", line)
        if m:
            self.progress.append((now, float(m.group(1))))
            return
        m = re.match(r"started (\w+) pid=(\d+)", line)
        if m:
            self.pids[m.group(1)] = int(m.group(2))
        if line.startswith("router "):
            routers = [pid for pid, cmd in children_of(os.getpid()).items() if "hil.transport.router" in cmd]
            if routers:
                self.pids["router"] = routers[0]
        if line.startswith("running "):  # the run starts now: every process's CPU so far
            self.cpu_start = self._cpu()
        elif line.startswith("finished:"):
            self.cpu_end = self._cpu()
        m = re.match(r"started recorder pid=(\d+)", line)
        if m:
            self.recorder_pid = int(m.group(1))
            if not self._sampler.is_alive():
                self._sampler.start()

    def _cpu(self) -> dict[str, float]:
        out = {name: cpu_s(pid) for name, pid in self.pids.items()}
        out["runner"] = time.process_time()  # the runner is this process (its sampler thread included)
        return {name: v for name, v in out.items() if v is not None}

    def cpu_per_tick_us(self, ticks: int) -> dict[str, float]:
        """CPU microseconds per tick of each process over the run (utime + stime, all threads)."""
        return per_tick_us(self.cpu_start, self.cpu_end, ticks)

    def _sample(self) -> None:
        while not self._stop.is_set():
            rss = rss_kib(self.recorder_pid) if self.recorder_pid and self.cpu_start else None
            if rss:  # from the run's start: before it, the process may not even be an interpreter yet
                self.rss_kib.append((time.monotonic(), rss))
            if self.cpu_start and not self.cpu_end:  # while the run runs
                for name, pid in list(self.pids.items()):
                    kib = rss_kib(pid)
                    if kib:
                        self.rss_all.setdefault(name, []).append(kib)
                if self.progress:  # every process's CPU at this session time: which one slows, if the loop does
                    self.cpu_along.append((self.progress[-1][1], self._cpu()))
            self._stop.wait(self._period)

    def close(self) -> None:
        self._stop.set()

    def cpu_per_tick_over(self, t_from_s: float, t_to_s: float) -> dict[str, float]:
        """CPU us per tick of each process over session time [t_from, t_to], from the samples inside it."""
        inside = [(t, cpu) for t, cpu in self.cpu_along if t_from_s <= t <= t_to_s]
        if len(inside) < 2 or inside[-1][0] <= inside[0][0]:
            return {}
        (t0, c0), (t1, c1) = inside[0], inside[-1]
        return per_tick_us(c0, c1, (t1 - t0) / DT_S)

    def rate_over(self, t_from_s: float, t_to_s: float) -> float:
        """Ticks/s over session time [t_from, t_to], from the progress reports nearest inside it."""
        inside = [(w, t) for w, t in self.progress if t_from_s <= t <= t_to_s]
        if len(inside) < 2:
            return float("nan")
        (w0, t0), (w1, t1) = inside[0], inside[-1]
        return (t1 - t0) / DT_S / (w1 - w0)


DT_S = 0.005  # paper-c's control period (checked in main)


def run_once(duration_s: float, loop_link: str, out: Path, probe: SessionProbe | None = None) -> rs.RunOutcome:
    previous = rs.say_line
    if probe is not None:
        rs.say_line = probe.say  # the runner's own lines, stamped here
    try:
        return rs.run_session(SCENARIO, [f"duration_s={duration_s}"], mode="lockstep", out=out,
                              verbose=probe is not None, loop_link=loop_link)
    finally:
        rs.say_line = previous


CPU_ORDER = ("plant", "controller", "platform", "recorder", "router", "runner", "total")


def format_cpu(per: dict[str, float]) -> str:
    return "  ".join(f"{name} {per[name]:4.0f}" for name in CPU_ORDER if name in per)


def speed(loop_links: list[str], duration_s: float, runs: int, floor_n: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        for link in loop_links:
            floors, ticks, cpu = [], [], []
            for i in range(runs):
                floors.append(measure_floor(FLOOR_FOR_LINK[link], floor_n, runs=1, warmup=300)["round_trips_per_s"])
                probe = SessionProbe()
                try:
                    outcome = run_once(duration_s, link, Path(tmp) / f"{link}-{i}.mcap", probe)
                finally:
                    probe.close()
                if not outcome.ok:
                    print(f"  {link}: run {i} FAILED: {outcome.failures}", flush=True)
                    continue
                ticks.append(outcome.ticks_per_s)
                cpu.append(probe.cpu_per_tick_us(outcome.ticks_done))
                print(f"  {link} run {i}: {outcome.ticks_per_s:6.0f} ticks/s   floor ({FLOOR_FOR_LINK[link]}) "
                      f"{floors[-1]:6.0f} round trips/s   ratio {outcome.ticks_per_s / floors[-1]:.2f}", flush=True)
                print(f"      CPU us/tick: {format_cpu(cpu[-1])}", flush=True)
            if ticks:
                tk, fl = statistics.median(ticks), statistics.median(floors)
                print(f"{link:>6} link: lockstep {tk:6.0f} ticks/s  floor {fl:6.0f} round trips/s  "
                      f"ratio {tk / fl:.2f} (target >= 0.70; medians of {len(ticks)} x {duration_s:g} s simulated)",
                      flush=True)
                names = [name for name in cpu[0] if all(name in c for c in cpu)]
                print(f"        CPU us/tick (medians): {format_cpu({n: statistics.median(c[n] for c in cpu) for n in names})}",
                      flush=True)


def long_run(hours: float, loop_link: str, out: Path | None) -> None:
    duration_s = hours * 3600.0
    probe = SessionProbe()
    with tempfile.TemporaryDirectory() as tmp:
        path = out or Path(tmp) / "long.mcap"
        start = time.monotonic()
        try:
            outcome = run_once(duration_s, loop_link, path, probe)
        finally:
            probe.close()
        wall = time.monotonic() - start
        size_mb = path.stat().st_size / 1e6 if path.exists() else float("nan")
    minute = 60.0
    first = probe.rate_over(0.0, minute)
    last = probe.rate_over(duration_s - minute, duration_s)
    overall = outcome.ticks_per_s
    print(f"long run: {duration_s:g} s simulated ({loop_link} link), {outcome.ticks_done}/{outcome.ticks_total} ticks "
          f"in {outcome.wall_s:.0f} s ({overall:.0f} ticks/s overall; {wall:.0f} s with start-up and metrics), "
          f"recording {size_mb:.0f} MB, ok={outcome.ok} {outcome.failures or ''}")
    print(f"  first simulated minute {first:6.0f} ticks/s   last simulated minute {last:6.0f} ticks/s   "
          f"last/first {last / first:.3f} (target within 5 %)")
    by_minute = [(m, probe.rate_over(m * minute, (m + 1) * minute)) for m in range(int(duration_s // minute))]
    by_minute = [(m, r) for m, r in by_minute if r == r]
    if by_minute:
        rates = sorted(r for _m, r in by_minute)
        median = statistics.median(rates)
        print(f"  per simulated minute: min {rates[0]:.0f}, median {median:.0f}, "
              f"max {rates[-1]:.0f} ticks/s over {len(rates)} minutes (a shared host's load shows here)")
    if len(by_minute) >= 10:
        # Drift, not noise: a least-squares line through every minute's rate, and the first against the last
        # five minutes (one minute each end is at the mercy of whatever else the host did then).
        slope, _ = np.polyfit([m for m, _r in by_minute], [r for _m, r in by_minute], 1)
        span = by_minute[-1][0] - by_minute[0][0]
        head = statistics.median(r for _m, r in by_minute[:5])
        tail = statistics.median(r for _m, r in by_minute[-5:])
        print(f"  drift: fitted line {100 * slope * span / median:+.1f} % of the median over the run; "
              f"median of the last 5 minutes / first 5: {tail / head:.3f}")
    if probe.rss_all:
        print("  RSS over the run (first / last sample, MiB): " + ", ".join(
            f"{name} {v[0] / 1024:.0f} / {v[-1] / 1024:.0f}" for name, v in probe.rss_all.items()))
    if probe.cpu_end:
        print(f"  CPU us/tick over the whole run: {format_cpu(probe.cpu_per_tick_us(outcome.ticks_done))}")
    five = 5 * minute
    head_cpu, tail_cpu = probe.cpu_per_tick_over(0.0, five), probe.cpu_per_tick_over(duration_s - five, duration_s)
    if head_cpu and tail_cpu:  # a process whose CPU per tick grows is where a drift comes from
        print(f"  CPU us/tick, first 5 simulated minutes: {format_cpu(head_cpu)}")
        print(f"  CPU us/tick, last 5 simulated minutes:  {format_cpu(tail_cpu)}")
    if probe.rss_kib:
        rss = [r for _w, r in probe.rss_kib]
        quarter = max(1, len(rss) // 4)
        print(f"  recorder RSS: first sample {rss[0] / 1024:.0f} MiB, after 1/4 of the run {rss[quarter] / 1024:.0f} MiB, "
              f"last {rss[-1] / 1024:.0f} MiB, max {max(rss) / 1024:.0f} MiB ({len(rss)} samples)")


def main(argv: list[str] | None = None) -> int:
    global DT_S
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--loop-link", action="append", choices=tuple(FLOOR_FOR_LINK), help="default: all three")
    p.add_argument("--duration-s", type=float, default=40.0, help="simulated seconds per speed run")
    p.add_argument("--runs", type=int, default=3, help="speed runs per loop link (0: none)")
    p.add_argument("--floor-n", type=int, default=3000, help="round trips per floor measurement")
    p.add_argument("--hours", type=float, default=0.0, help="also one long run of this many simulated hours")
    p.add_argument("--long-link", choices=tuple(FLOOR_FOR_LINK), default="router")
    p.add_argument("--long-out", type=Path, default=None, help="keep the long run's recording here")
    args = p.parse_args(argv)
    from hil.scenario.build import build
    from hil.scenario.schema import load_scenario

    DT_S = build(load_scenario(SCENARIO)).control_dt_s
    info = cores()
    print(f"lockstep speed, {SCENARIO}, {info['usable_cores']} usable cores; floor = bare ping-pong, same topology, "
          f"measured between the runs", flush=True)
    if args.runs > 0:
        speed(args.loop_link or list(FLOOR_FOR_LINK), args.duration_s, args.runs, args.floor_n)
    if args.hours > 0:
        long_run(args.hours, args.long_link, args.long_out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
