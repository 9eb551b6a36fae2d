"""Real-time closed loop with all four services, beside the bare Zenoh floor of the same run.

    python -m benchmarks.realtime_loop [--duration-s 60] [--rates 200 500 1000] [--runs 1]
                                       [--priority both|on|off] [--loop-link peer --loop-link router]

For each control rate, link layout and scheduling it runs `hil run paper-c --mode real-time --set
rig.timing.control_rate_hz=R` (default: real time's own defaults, plant and controller peer to peer,
--rt-priority) and reads the adapter's plant/timing stream back:

* latency = arrival of controller/command at the adapter - publish of the plant/measurement it
  answers (paired by measurement_seq, one clock): the loop's round trip plus the controller's step;
* a missed deadline = a period whose command had not reached the adapter when the next began; each
  is checked against the adapter's own wake-ups: one whose measurement went out so late (wake_late_s
  of its period) that the usual answer could not make it, or whose period began past the deadman, is
  a host stall the timing stream shows; the others are counted apart.

The floors, measured in the same run (benchmarks.zenoh_floor, ping-pong RTT, 150 B, control QoS):
"loop" is the peer floor placed as the loop is (ping where the plant runs, echo where the controller
runs, SCHED_FIFO, the same Zenoh runtimes), the like-for-like floor of the peer-linked loop; "router"
the same exchange through a router, unplaced, as the router layout's. Targets (issue 18): p50 <= 1.5x
and p99 <= 2x the floor's; 200 Hz: no missed deadline; 500 Hz: <= 0.1 % missed. Prints numbers; not a
test.
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

import hil.session.run as rs
from benchmarks.proc import RT_WAIT_S, children_of, thread_cpu_s
from benchmarks.stall_sentinel import Sentinel, overlapping
from benchmarks.zenoh_floor import cores, measure_floor, measure_loop_floor, measure_loop_ladder
from hil.recording.reader import open_recording

MISS_TARGETS = {200.0: 0.0, 500.0: 0.001}  # rate -> missed-deadline fraction allowed
P50_FACTOR, P99_FACTOR = 1.5, 2.0  # against the floor of the loop's layout


def loop_figures(path: Path) -> dict:
    rec = open_recording(path)
    timing = rec.stream(next(tp for tp in rec.topics if tp.endswith("/plant/timing")))
    period_s = float(np.median(np.diff(np.asarray(timing["header.t"], dtype=float))))
    rx = np.asarray(timing["command_receive_ns"], dtype=np.int64)
    tx = np.asarray(timing["measurement_publish_ns"], dtype=np.int64)
    missed = np.asarray(timing["deadline_missed"], dtype=bool)
    wake_s = np.asarray(timing["wake_late_s"], dtype=float)
    answered = rx > 0
    lat_us = np.sort((rx[answered] - tx[answered]) / 1e3)
    p50_s = float(np.percentile(lat_us, 50)) * 1e-6
    # Row k times measurement k-1: it went out wake_s[k-1] late, so an answer of the usual latency came after
    # boundary k when wake_s[k-1] + p50 > period; a period that began past the deadman is missed by itself.
    idx = np.flatnonzero(missed)
    stall = [(i > 0 and wake_s[i - 1] + p50_s > period_s) or wake_s[i] > 3 * period_s for i in idx]
    unexplained = [int(i) for i, s in zip(idx, stall) if not s]
    states = rec.stream(next(tp for tp in rec.topics if tp.endswith("/plant/state")))
    arm = list(states["arm_state"])
    safe = [e.detail for e in rec.stream(next(tp for tp in rec.topics if tp.endswith("/events")))
            if e.kind == "safe_entered"]
    late = [(rx[i] - tx[i]) / 1e3 if rx[i] > 0 else float("inf") for i in unexplained]  # inf: not before the boundary
    # Which side was late: the controller's own stamp on its answer (same host, same clock) splits the exchange.
    commands = rec.stream(next(tp for tp in rec.topics if tp.endswith("/controller/command")))
    answered_at = dict(zip((int(v) for v in commands["measurement_seq"]),
                           (int(v) for v in commands["header.publish_time_ns"])))
    mseq = np.asarray(timing["measurement_seq"], dtype=np.int64)
    split = []
    for i in unexplained[:5]:
        stamp = answered_at.get(int(mseq[i]))
        split.append("no answer" if stamp is None else f"answered {(stamp - tx[i]) / 1e3:.0f} us after the measurement")
    return {
        "periods": len(missed), "misses": int(missed.sum()), "miss_fraction": float(missed.mean()) if len(missed) else 0.0,
        "misses_host_stall": int(sum(stall)), "misses_unexplained": len(unexplained),
        "unexplained_latency_us": [round(v) if v != float("inf") else "none" for v in late[:5]],
        "unexplained_split": split,
        # wall-clock windows of the unexplained misses: measurement out -> the next period's boundary
        "unexplained_windows": [(int(tx[i]), int(tx[i] + period_s * 1e9)) for i in unexplained],
        "p50_us": float(np.percentile(lat_us, 50)), "p99_us": float(np.percentile(lat_us, 99)),
        "p999_us": float(np.percentile(lat_us, 99.9)), "max_us": float(lat_us[-1]),
        "wake_late_p99_us": float(np.percentile(wake_s, 99)) * 1e6, "wake_late_max_ms": float(wake_s.max()) * 1e3,
        "armed_fraction": arm.count("ARMED") / len(arm), "safe": safe,
    }


class ThreadProbe:
    """Every thread's CPU in each process of a session between the runner's "running" and "finished" lines."""

    def __init__(self) -> None:
        self.pids: dict[str, int] = {}
        self.start: dict[str, dict[str, float]] = {}
        self.end: dict[str, dict[str, float]] = {}

    def say(self, line: str) -> None:
        m = re.match(r"started ([\w-]+) pid=(\d+)", line)
        if m:
            self.pids[m.group(1)] = int(m.group(2))
        elif line.startswith("router "):
            self.pids.update({"router": pid for pid, cmd in children_of(os.getpid()).items() if "hil.transport.router" in cmd})
        elif line.startswith("running "):
            self.start = {name: thread_cpu_s(pid) for name, pid in self.pids.items()}
        elif line.startswith("finished:"):
            self.end = {name: thread_cpu_s(pid) for name, pid in self.pids.items()}

    def per_period_us(self, periods: int) -> dict[str, dict[str, float]]:
        return {name: {t: 1e6 * (v - self.start.get(name, {}).get(t, 0.0)) / periods for t, v in sorted(threads.items())
                       if v - self.start.get(name, {}).get(t, 0.0) > 0}
                for name, threads in self.end.items()}


def session(rate: float, duration_s: float, link: str, rt: bool, out: Path, probe: ThreadProbe | None):
    previous = rs.say_line
    if probe is not None:
        rs.say_line = probe.say  # the runner's own lines (pids, running, finished)
    try:
        return rs.run_session("paper-c", [f"duration_s={duration_s}", f"rig.timing.control_rate_hz={rate}"],
                              mode="real-time", out=out, verbose=probe is not None, rt_priority=rt, loop_link=link,
                              rt_wait_s=RT_WAIT_S)
    finally:
        rs.say_line = previous


def verdicts(rate: float, f: dict, floor: dict) -> str:
    out = []
    miss_target = MISS_TARGETS.get(rate)
    if miss_target is not None:
        out.append(f"misses {'met' if f['miss_fraction'] <= miss_target else 'NOT met'} (<= {miss_target:.1%})")
    out.append(f"p50 {f['p50_us'] / floor['rtt_p50_us']:.2f}x floor ({'met' if f['p50_us'] <= P50_FACTOR * floor['rtt_p50_us'] else 'NOT met'}, "
               f"<= {P50_FACTOR}x)")
    out.append(f"p99 {f['p99_us'] / floor['rtt_p99_us']:.2f}x floor ({'met' if f['p99_us'] <= P99_FACTOR * floor['rtt_p99_us'] else 'NOT met'}, "
               f"<= {P99_FACTOR:g}x)")
    return "; ".join(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--duration-s", type=float, default=60.0)
    p.add_argument("--rates", type=float, nargs="+", default=[200.0, 500.0, 1000.0])
    p.add_argument("--runs", type=int, default=1, help="sessions per rate, layout and scheduling")
    p.add_argument("--priority", choices=("both", "on", "off"), default="on",
                   help="with --rt-priority (SCHED_FIFO + CPU pinning, real time's default), without, or both")
    p.add_argument("--floor-n", type=int, default=3000)
    p.add_argument("--loop-link", action="append", choices=("router", "peer", "mesh"),
                   help="hil run --loop-link layouts to run (repeatable; default: peer, real time's default)")
    p.add_argument("--keep", type=Path, default=None, metavar="DIR",
                   help="keep the recording of every run with a missed deadline the adapter's timing does not explain")
    p.add_argument("--sentinel", action="store_true",
                   help="watch every CPU from SCHED_FIFO 99 during each session (benchmarks.stall_sentinel) and "
                        "name the host stalls under the misses the adapter's timing does not explain")
    p.add_argument("--floor-ladder", action="store_true",
                   help="also the loop-placed floor with each of the loop's additions in turn (direct callbacks, "
                        "advanced publishers, the recorder's copy through a router: benchmarks.zenoh_floor)")
    p.add_argument("--thread-cpu", action="store_true",
                   help="print every process's CPU per period, by thread (from /proc, over the run)")
    args = p.parse_args(argv)
    info = cores()
    print(f"real-time loop: paper-c, {args.duration_s:g} s per run, {info['usable_cores']} usable cores "
          f"({info['cpu_count']} CPUs), Python {sys.version.split()[0]}", flush=True)
    links = args.loop_link or ["peer"]
    floors = {"router": measure_floor("router", args.floor_n, runs=3)}
    placed = measure_loop_floor(args.floor_n, runs=3)
    floors["loop"] = placed if placed is not None else measure_floor("peer", args.floor_n, runs=3)
    for name, f in floors.items():
        where = f" (ping CPU {f['placement']['plant']}, echo CPU {f['placement']['controller']}, SCHED_FIFO)" if "placement" in f else ""
        print(f"floor {name:>6}: RTT p50 {f['rtt_p50_us']:6.0f} us  p99 {f['rtt_p99_us']:6.0f} us  p99.9 "
              f"{f['rtt_p999_us']:6.0f} us  {f['round_trips_per_s']:5.0f} round trips/s{where}", flush=True)
    for step in (measure_loop_ladder(args.floor_n, runs=3) or []) if args.floor_ladder else []:
        print(f"floor ladder {step['extras']:>24}: RTT p50 {step['rtt_p50_us']:6.0f} us  p99 {step['rtt_p99_us']:6.0f} us  "
              f"p99.9 {step['rtt_p999_us']:6.0f} us", flush=True)
    priorities = {"both": [True, False], "on": [True], "off": [False]}[args.priority]
    with tempfile.TemporaryDirectory() as tmp:
        for rate, link, rt, run in [(r, k, q, i) for r in args.rates for k in links for q in priorities
                                    for i in range(args.runs)]:
            out = Path(tmp) / f"loop-{rate:g}-{link}-{int(rt)}-{run}.mcap"
            probe = ThreadProbe() if args.thread_cpu else None
            sentinel = Sentinel().start() if args.sentinel else None
            try:
                outcome = session(rate, args.duration_s, link, rt, out, probe)
            finally:
                stalls = sentinel.stop() if sentinel is not None else None
            label = f"{rate:5.0f} Hz {link:>6} rt-priority {'on ' if rt else 'off'} run {run + 1}"
            if not out.exists():
                print(f"{label}: FAILED {outcome.failures}")
                continue
            f = loop_figures(out)
            if args.keep is not None and f["misses_unexplained"]:
                args.keep.mkdir(parents=True, exist_ok=True)
                shutil.copy2(out, args.keep / out.name)
            floor = floors["router" if link == "router" else "loop"]
            c = (outcome.metrics or {}).get("C_efficiency")
            print(f"{label}: latency p50 {f['p50_us']:5.0f} us  p99 {f['p99_us']:5.0f} us  p99.9 {f['p999_us']:5.0f} us  "
                  f"max {f['max_us']:6.0f} us | missed {f['misses']}/{f['periods']} ({f['miss_fraction']:.3%}; "
                  f"{f['misses_host_stall']} after a late wake-up of the adapter, {f['misses_unexplained']} other"
                  + (f", their latency {f['unexplained_latency_us']} us ({'; '.join(f['unexplained_split'])})"
                     if f["misses_unexplained"] else "")
                  + f") | wake late p99 {f['wake_late_p99_us']:.0f} us, max {f['wake_late_max_ms']:.1f} ms | "
                  f"ARMED {f['armed_fraction']:.1%}" + (f" | C_efficiency {c:.4f}" if c is not None else "")
                  + f" | {verdicts(rate, f, floor)}", flush=True)
            if stalls is not None:
                print("      host stalls (SCHED_FIFO 99 sentinel, > 1 ms): " + ", ".join(
                    f"CPU {c['cpu']} watcher FAILED ({c['failed']})" if "failed" in c else
                    f"CPU {c['cpu']} {len(c['stalls'])} (worst {max((v for _, v in c['stalls']), default=0) / 1e6:.1f} ms)"
                    for c in stalls))
                unders = [overlapping(stalls, a, b) for a, b in f["unexplained_windows"]]
                seen = sum(1 for u in unders if u)
                unwatched = [c["cpu"] for c in stalls if "failed" in c]
                print(f"      the {len(unders)} misses the adapter's wake-ups do not explain: {seen} under a host stall "
                      f"the sentinel saw, {len(unders) - seen} without one"
                      + (f" (CPU {', '.join(map(str, unwatched))} unwatched: those are not known)" if unwatched else ""))
                for under in unders[:10]:
                    print("      unexplained miss: " + (", ".join(f"CPU {c} stalled {ms:.1f} ms" for c, ms in under)
                                                        if under else "no host stall seen"))
            for detail in f["safe"][:3]:
                print(f"      SAFE: {detail}")
            if probe is not None:
                for name, threads in probe.per_period_us(f["periods"]).items():
                    print(f"      CPU us/period {name:>10}: total {sum(threads.values()):6.0f} | "
                          + ", ".join(f"{t} {v:.0f}" for t, v in sorted(threads.items(), key=lambda kv: -kv[1]) if v >= 1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
