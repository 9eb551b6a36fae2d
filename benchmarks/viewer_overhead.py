"""Do the live viewers slow the loop? `hil run` with no viewer, with `--viewer out.rrd` (rerun) and with
`--foxglove-port` and a Foxglove client subscribed, alternating.

    python -m benchmarks.viewer_overhead [--duration-s 10] [--runs 2] [--mode lockstep --mode real-time]
                                         [--viewer off --viewer rerun --viewer foxglove] [--rt-priority]

Prints numbers, asserts nothing. Per mode and run, each viewer in turn (the same session; alternation spreads
a shared machine's drift over all of them):

* rerun: the live viewer writing an .rrd;
* foxglove: the Foxglove bridge with the independent client of tests/foxglove_client (node) subscribed to what
  the shipped live layout shows (scene, the crane's frames, plant/state, controller/status and /command,
  events and their log), the first tick waiting for its subscription;
* lockstep: ticks/s (the loop's own speed: every tick waits for all participants);
* real-time: the loop latency, controller/command publish time minus the plant/measurement
  publish time of the same period (one host, one clock), p50 / p99 / max, and how many periods
  have no command.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

os.environ.setdefault("RERUN_ANALYTICS", "0")

import hil.session.run as rs  # noqa: E402
from benchmarks.proc import RT_WAIT_S  # noqa: E402
from hil.recording.reader import open_recording  # noqa: E402
from hil.transport import keys  # noqa: E402
from hil.session.processes import free_loopback_port  # noqa: E402

SCENARIO = "paper-c"
VIEWERS = ("off", "rerun", "foxglove")


def loop_latency_s(path: Path, session: str = "local") -> tuple[np.ndarray, int]:
    """Command publish time - measurement publish time per measurement seq (s), and periods without a command."""
    rec = open_recording(path)
    meas = rec.stream(keys.topic(session, "plant/measurement"))
    cmd = rec.stream(keys.topic(session, "controller/command"))
    sent = dict(zip(np.asarray(meas["header.seq"]).tolist(), np.asarray(meas["header.publish_time_ns"]).tolist()))
    lat = [(p - sent[s]) * 1e-9 for s, p in zip(np.asarray(cmd["measurement_seq"]).tolist(),
                                                 np.asarray(cmd["header.publish_time_ns"]).tolist()) if s in sent]
    return np.asarray(lat), len(sent) - len(lat)


FOXGLOVE_CLIENT = Path(__file__).resolve().parents[1] / "tests" / "foxglove_client" / "client.js"
LAYOUT_TOPICS = ("viz/crane", "viz/platform", "viz/crane_tf", "plant/state", "controller/status", "controller/command",
                 "events", "viz/log")  # what the shipped live layout subscribes to


def _foxglove_client(port: int) -> subprocess.Popen:
    topics = ",".join(f"hil/local/{name}" for name in LAYOUT_TOPICS)
    return subprocess.Popen(["node", str(FOXGLOVE_CLIENT), f"ws://127.0.0.1:{port}", topics, "600"],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)


def one(mode: str, duration_s: float, viewer: str, tmp: Path, i: int, rt_priority: bool = False) -> dict:
    out = tmp / f"{mode}-{i}-{viewer}.mcap"
    client, foxglove = None, None
    if viewer == "foxglove":
        port = free_loopback_port()
        client = _foxglove_client(port)
        foxglove = rs.FoxgloveServe(port=port, wait_s=60.0)
    try:
        outcome = rs.run_session(SCENARIO, [f"duration_s={duration_s}"], mode=mode, out=out, verbose=False,
                                 viewer=str(out.with_suffix(".rrd")) if viewer == "rerun" else None,
                                 foxglove=foxglove, rt_priority=rt_priority and mode == "real-time",
                                 rt_wait_s=RT_WAIT_S)
    except Exception as exc:  # e.g. a recorder killed at shutdown on a loaded machine: report, go on
        return {"ticks_per_s": float("nan"), "ticks": 0, "failures": [f"{type(exc).__name__}: {exc}"]}
    row = {"ticks_per_s": outcome.ticks_per_s, "ticks": outcome.ticks_done, "failures": outcome.failures}
    if client is not None:  # it ends when the bridge closes
        try:
            got = json.loads(client.communicate(timeout=60)[0] or "{}").get("topics", {})
            row["client_messages"] = sum(len(t["messages"]) for t in got.values())
        except (subprocess.TimeoutExpired, ValueError) as exc:
            client.kill()
            row["failures"].append(f"foxglove client: {exc}")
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
    p.add_argument("--viewer", action="append", choices=VIEWERS, default=None,
                   help="which to compare (default: all; foxglove needs node and tests/foxglove_client's npm ci)")
    p.add_argument("--rt-priority", action="store_true",
                   help="real-time runs with the services at SCHED_FIFO (hil run --rt-priority), as on hardware")
    args = p.parse_args(argv)
    modes = args.mode or ["lockstep", "real-time"]
    viewers = args.viewer or [v for v in VIEWERS if v != "foxglove" or shutil.which("node")]
    print(f"cores: {os.cpu_count()}, load average: {os.getloadavg()[0]:.1f}"
          f"{', real-time runs at SCHED_FIFO (--rt-priority)' if args.rt_priority else ''}")
    with tempfile.TemporaryDirectory() as tmp:
        for mode in modes:
            rows: dict[str, list[dict]] = {v: [] for v in viewers}
            for i in range(args.runs):
                for viewer in viewers:
                    row = one(mode, args.duration_s, viewer, Path(tmp), i, args.rt_priority)
                    rows[viewer].append(row)
                    extra = (f", loop latency p50 {row['p50_ms']:.3f} ms p99 {row['p99_ms']:.3f} ms "
                             f"max {row['max_ms']:.2f} ms, {row['missing']} periods without a command"
                             if "p50_ms" in row else "")
                    if "client_messages" in row:
                        extra += f", the client got {row['client_messages']} messages"
                    fail = f"  [{'; '.join(row['failures'])[:120]}]" if row["failures"] else ""
                    print(f"{mode:9s} run {i} viewer {viewer:8s}: {row['ticks_per_s']:.0f} ticks/s{extra}{fail}",
                          flush=True)
            for viewer in viewers:
                r = rows[viewer]
                line = f"{mode:9s} viewer {viewer:8s} median: {statistics.median(x['ticks_per_s'] for x in r):.0f} ticks/s"
                if all("p50_ms" in x for x in r):
                    line += (f", loop latency p50 {statistics.median(x['p50_ms'] for x in r):.3f} ms, "
                             f"p99 {statistics.median(x['p99_ms'] for x in r):.3f} ms")
                print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
