"""Does the live viewer slow the loop? `hil run` with and without `--viewer out.rrd`, alternating.

    python -m benchmarks.viewer_overhead [--duration-s 10] [--runs 2] [--mode lockstep --mode real-time] [--rt-priority]

Prints numbers, asserts nothing. Per mode and run, viewer off then on (the same session, the
viewer writing an .rrd; alternation spreads a shared machine's drift over both):

* lockstep: ticks/s (the loop's own speed: every tick waits for all participants);
* real-time: the loop latency, controller/command publish time minus the plant/measurement
  publish time of the same period (one host, one clock), p50 / p99 / max, and how many periods
  have no command.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np

os.environ.setdefault("RERUN_ANALYTICS", "0")

import hil.session.run as rs  # noqa: E402
from hil.recording.reader import open_recording  # noqa: E402
from hil.transport import keys

SCENARIO = "paper-c"


def loop_latency_s(path: Path, session: str = "local") -> tuple[np.ndarray, int]:
    """Command publish time - measurement publish time per measurement seq (s), and periods without a command."""
    rec = open_recording(path)
    meas = rec.stream(keys.topic(session, "plant/measurement"))
    cmd = rec.stream(keys.topic(session, "controller/command"))
    sent = dict(zip(np.asarray(meas["header.seq"]).tolist(), np.asarray(meas["header.publish_time_ns"]).tolist()))
    lat = [(p - sent[s]) * 1e-9 for s, p in zip(np.asarray(cmd["measurement_seq"]).tolist(),
                                                 np.asarray(cmd["header.publish_time_ns"]).tolist()) if s in sent]
    return np.asarray(lat), len(sent) - len(lat)


def one(mode: str, duration_s: float, viewer: bool, tmp: Path, i: int, rt_priority: bool = False) -> dict:
    out = tmp / f"{mode}-{i}-{'on' if viewer else 'off'}.mcap"
    try:
        outcome = rs.run_session(SCENARIO, [f"duration_s={duration_s}"], mode=mode, out=out, verbose=False,
                                 viewer=str(out.with_suffix(".rrd")) if viewer else None,
                                 rt_priority=rt_priority and mode == "real-time")
    except Exception as exc:  # e.g. a recorder killed at shutdown on a loaded machine: report, go on
        return {"ticks_per_s": float("nan"), "ticks": 0, "failures": [f"{type(exc).__name__}: {exc}"]}
    row = {"ticks_per_s": outcome.ticks_per_s, "ticks": outcome.ticks_done, "failures": outcome.failures}
    if mode == "real-time" and out.exists():
        try:
            lat, missing = loop_latency_s(out)
        except (KeyError, ValueError) as exc:
            row["failures"].append(f"no latency: {exc}")
            return row
        row.update(p50_ms=1e3 * float(np.percentile(lat, 50)), p99_ms=1e3 * float(np.percentile(lat, 99)),
                   max_ms=1e3 * float(lat.max()), missing=missing)
    return row


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration-s", type=float, default=10.0)
    p.add_argument("--runs", type=int, default=2)
    p.add_argument("--mode", action="append", choices=("lockstep", "real-time"), default=None)
    p.add_argument("--rt-priority", action="store_true",
                   help="real-time runs with the services at SCHED_FIFO (hil run --rt-priority), as on hardware")
    args = p.parse_args(argv)
    modes = args.mode or ["lockstep", "real-time"]
    print(f"cores: {os.cpu_count()}, load average: {os.getloadavg()[0]:.1f}"
          f"{', real-time runs at SCHED_FIFO (--rt-priority)' if args.rt_priority else ''}")
    with tempfile.TemporaryDirectory() as tmp:
        for mode in modes:
            rows: dict[bool, list[dict]] = {False: [], True: []}
            for i in range(args.runs):
                for viewer in (False, True):
                    row = one(mode, args.duration_s, viewer, Path(tmp), i, args.rt_priority)
                    rows[viewer].append(row)
                    extra = (f", loop latency p50 {row['p50_ms']:.3f} ms p99 {row['p99_ms']:.3f} ms "
                             f"max {row['max_ms']:.2f} ms, {row['missing']} periods without a command"
                             if "p50_ms" in row else "")
                    fail = f"  [{'; '.join(row['failures'])[:120]}]" if row["failures"] else ""
                    print(f"{mode:9s} run {i} viewer {'on ' if viewer else 'off'}: {row['ticks_per_s']:.0f} ticks/s"
                          f"{extra}{fail}", flush=True)
            for viewer in (False, True):
                r = rows[viewer]
                line = f"{mode:9s} viewer {'on ' if viewer else 'off'} median: " \
                       f"{statistics.median(x['ticks_per_s'] for x in r):.0f} ticks/s"
                if all("p50_ms" in x for x in r):
                    line += (f", loop latency p50 {statistics.median(x['p50_ms'] for x in r):.3f} ms, "
                             f"p99 {statistics.median(x['p99_ms'] for x in r):.3f} ms")
                print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
