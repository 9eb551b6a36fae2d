"""Real-time closed loop with all four services, beside the bare Zenoh floor of the same run.

    python -m benchmarks.realtime_loop [--duration-s 60] [--rates 200 500] [--priority both|on|off]

For each control rate (and with / without --rt-priority) it runs `hil run paper-c --mode
real-time --set rig.timing.control_rate_hz=R` (router topology: every service a client of one
Python router, as `hil run` deploys them) and reads the adapter's plant/timing stream back:

* latency = arrival of controller/command at the adapter - publish of the plant/measurement it
  answers (paired by measurement_seq, one clock): one round trip through the router plus the
  controller's step;
* a missed deadline = a period whose command had not reached the adapter when the next began.

The floor is benchmarks.zenoh_floor.measure_floor (ping-pong RTT, 150 B, control QoS) in the
same topology (router) and, for reference, peer to peer (this benchmark runs the router layout; `hil run
--loop-link peer|mesh` links the loop directly, and `lockstep_speed` measures those layouts).
Prints numbers; not a test.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.zenoh_floor import cores, measure_floor
from hil.recording.reader import open_recording
from hil.session.run import run_session

TARGETS = {200.0: (0.001, 1.5e-3), 500.0: (0.01, None)}  # rate -> (miss fraction, p99 s)


def loop_figures(path: Path) -> dict:
    rec = open_recording(path)
    timing = rec.stream(next(tp for tp in rec.topics if tp.endswith("/plant/timing")))
    rx = np.asarray(timing["command_receive_ns"], dtype=np.int64)
    tx = np.asarray(timing["measurement_publish_ns"], dtype=np.int64)
    missed = np.asarray(timing["deadline_missed"], dtype=bool)
    answered = rx > 0
    lat_us = np.sort((rx[answered] - tx[answered]) / 1e3)
    states = rec.stream(next(tp for tp in rec.topics if tp.endswith("/plant/state")))
    arm = list(states["arm_state"])
    safe = [e.detail for e in rec.stream(next(tp for tp in rec.topics if tp.endswith("/events")))
            if e.kind == "safe_entered"]
    wake = np.asarray(timing["wake_late_s"]) * 1e6
    return {
        "periods": len(missed),
        "misses": int(missed.sum()),
        "miss_fraction": float(missed.mean()) if len(missed) else 0.0,
        "p50_us": float(np.percentile(lat_us, 50)), "p99_us": float(np.percentile(lat_us, 99)),
        "p999_us": float(np.percentile(lat_us, 99.9)), "max_us": float(lat_us[-1]),
        "wake_late_p99_us": float(np.percentile(wake, 99)),
        "armed_fraction": arm.count("ARMED") / len(arm), "safe": safe,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--duration-s", type=float, default=60.0)
    p.add_argument("--rates", type=float, nargs="+", default=[200.0, 500.0])
    p.add_argument("--priority", choices=("both", "on", "off"), default="both",
                   help="with --rt-priority (SCHED_FIFO + CPU pinning), without, or both")
    p.add_argument("--floor-n", type=int, default=3000)
    p.add_argument("--loop-link", action="append", choices=("router", "peer", "mesh"),
                   help="hil run --loop-link layouts to run (repeatable; default: router)")
    args = p.parse_args(argv)
    info = cores()
    print(f"real-time loop: paper-c, {args.duration_s:g} s per run, {info['usable_cores']} usable cores "
          f"({info['cpu_count']} CPUs), Python {sys.version.split()[0]}", flush=True)
    floors = {t: measure_floor(t, args.floor_n, runs=3) for t in ("router", "peer")}
    for t, f in floors.items():
        print(f"floor {t:>6}: RTT p50 {f['rtt_p50_us']:6.0f} us  p99 {f['rtt_p99_us']:6.0f} us  p99.9 "
              f"{f['rtt_p999_us']:6.0f} us  {f['round_trips_per_s']:5.0f} round trips/s", flush=True)
    priorities = {"both": [False, True], "on": [True], "off": [False]}[args.priority]
    with tempfile.TemporaryDirectory() as tmp:
        for rate, link, rt in [(r, k, p) for r in args.rates for k in args.loop_link or ["router"] for p in priorities]:
                out = Path(tmp) / f"loop-{rate:g}-{link}-{int(rt)}.mcap"
                outcome = run_session("paper-c", [f"duration_s={args.duration_s}", f"rig.timing.control_rate_hz={rate}"],
                                      mode="real-time", out=out, verbose=False, rt_priority=rt, loop_link=link)
                if not out.exists():
                    print(f"{rate:5.0f} Hz rt={'on' if rt else 'off'}: FAILED {outcome.failures}")
                    continue
                f = loop_figures(out)
                floor = floors["router"]["rtt_p50_us"]
                miss_target, p99_target = TARGETS.get(rate, (None, None))
                verdict = []
                if miss_target is not None:
                    verdict.append(f"misses {'met' if f['miss_fraction'] <= miss_target else 'NOT met'} "
                                   f"(<= {miss_target:.1%})")
                if p99_target is not None:
                    verdict.append(f"p99 {'met' if f['p99_us'] <= p99_target * 1e6 else 'NOT met'} (<= {p99_target * 1e3:g} ms)")
                verdict.append(f"p50 {'met' if f['p50_us'] <= 1.3 * floor else 'NOT met'} (<= 1.3x floor)")
                c = (outcome.metrics or {}).get("C_efficiency")
                print(f"{rate:5.0f} Hz {link:>6} rt-priority {'on ' if rt else 'off'}: latency p50 {f['p50_us']:6.0f} us "
                      f"({f['p50_us'] / floor:.2f}x router floor)  p99 {f['p99_us']:6.0f} us  p99.9 {f['p999_us']:6.0f} us  "
                      f"max {f['max_us']:6.0f} us | missed {f['misses']}/{f['periods']} ({f['miss_fraction']:.3%}) | "
                      f"wake late p99 {f['wake_late_p99_us']:.0f} us | ARMED {f['armed_fraction']:.1%}"
                      + (f" | C_efficiency {c:.4f}" if c is not None else "")
                      + f" | {'; '.join(verdict)}", flush=True)
                for detail in f["safe"][:3]:
                    print(f"      SAFE: {detail}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
