"""Host stalls, seen from above the loop: one SCHED_FIFO 99 process per CPU that wakes every few ms.

    python -m benchmarks.stall_sentinel [--interval-ms 2] [--threshold-ms 1] [--priority 99]

A thread at the top real-time priority, pinned to one CPU, is held back only by what holds that CPU
from everything scheduled: the hypervisor running another guest on it (steal), or the kernel with
preemption off. A wake-up of it later than `threshold_ms` is therefore a host stall of that CPU, whatever
ran at the loop's priority. `realtime_loop --sentinel` runs it beside each session and names the stalls
that overlap a missed deadline the adapter's own wake-ups do not explain (a stall of the controller's
CPU, which the adapter's timing stream cannot show).

Each CPU's process prints, when it gets SIGTERM, one JSON line: {"cpu": n, "wakeups": w, "stalls":
[[wall_ns, late_ns], ...]}. Its own cost: a wake-up per interval (~10-20 us of CPU each, above the loop).
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

INTERVAL_MS = 2.0
THRESHOLD_MS = 1.0
PRIORITY = 99


def watch(cpu: int, interval_s: float, threshold_s: float, priority: int) -> int:
    os.sched_setaffinity(0, {cpu})
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    stopping = []
    signal.signal(signal.SIGTERM, lambda *_: stopping.append(True))
    stalls: list[list[int]] = []
    wakeups = 0
    interval_ns, threshold_ns = int(interval_s * 1e9), int(threshold_s * 1e9)
    due = time.monotonic_ns() + interval_ns
    while not stopping:
        delay = due - time.monotonic_ns()
        if delay > 0:
            time.sleep(delay / 1e9)
        now = time.monotonic_ns()
        wakeups += 1
        if now - due > threshold_ns:
            stalls.append([time.time_ns() - (now - due), now - due])  # wall clock when it should have woken
        due = max(due + interval_ns, now + interval_ns // 2)  # after a stall, no burst of catch-up wake-ups
    print(json.dumps({"cpu": cpu, "wakeups": wakeups, "stalls": stalls}), flush=True)
    return 0


@dataclass
class Sentinel:
    """One watcher process per CPU, started and stopped around a session."""

    interval_ms: float = INTERVAL_MS
    threshold_ms: float = THRESHOLD_MS
    procs: list[tuple[int, subprocess.Popen]] = field(default_factory=list)  # (CPU, its watcher)

    def start(self) -> "Sentinel":
        for cpu in sorted(os.sched_getaffinity(0)):
            self.procs.append((cpu, subprocess.Popen(
                [sys.executable, "-m", "benchmarks.stall_sentinel", "--watch-cpu", str(cpu),
                 "--interval-ms", str(self.interval_ms), "--threshold-ms", str(self.threshold_ms)],
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)))
        return self

    def stop(self) -> list[dict]:
        """Each CPU's {"cpu", "wakeups", "stalls": [[wall_ns, late_ns], ...]}; a watcher that did not report
        gives {"cpu", "failed": why} instead, so an unwatched CPU is never read as one without stalls."""
        out = []
        for _cpu, proc in self.procs:
            proc.terminate()
        for cpu, proc in self.procs:
            text, err = proc.communicate(timeout=10)
            lines = text.strip().splitlines()
            try:
                out.append(json.loads(lines[-1]) if proc.returncode == 0 and lines else
                           {"cpu": cpu, "failed": f"exit {proc.returncode}: {(err.strip().splitlines() or ['no output'])[-1]}"})
            except json.JSONDecodeError:
                out.append({"cpu": cpu, "failed": f"not a report: {lines[-1][:80]!r}"})
        self.procs = []
        return out


def overlapping(stalls: list[dict], start_ns: int, end_ns: int) -> list[tuple[int, float]]:
    """(cpu, stall ms) of every stall that overlaps the wall-clock window [start_ns, end_ns]."""
    return [(s["cpu"], late / 1e6) for s in stalls for at, late in s.get("stalls", ())
            if at <= end_ns and at + late >= start_ns]


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--interval-ms", type=float, default=INTERVAL_MS)
    p.add_argument("--threshold-ms", type=float, default=THRESHOLD_MS)
    p.add_argument("--priority", type=int, default=PRIORITY)
    p.add_argument("--duration-s", type=float, default=10.0, help="without --watch-cpu: watch every CPU this long")
    p.add_argument("--watch-cpu", type=int, default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.watch_cpu is not None:
        try:
            return watch(args.watch_cpu, args.interval_ms / 1e3, args.threshold_ms / 1e3, args.priority)
        except PermissionError:
            print("stall sentinel: SCHED_FIFO refused (needs root or CAP_SYS_NICE)", file=sys.stderr)
            return 1
    sentinel = Sentinel(args.interval_ms, args.threshold_ms).start()
    time.sleep(args.duration_s)  # the measurement itself: watch for this long
    for cpu in sentinel.stop():
        worst = max((late for _, late in cpu["stalls"]), default=0) / 1e6
        print(f"CPU {cpu['cpu']}: {cpu['wakeups']} wake-ups, {len(cpu['stalls'])} later than {args.threshold_ms:g} ms"
              f" (worst {worst:.1f} ms)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
