"""Recorder soak: the real recorder service, a sustained stream from another process, over Zenoh.

    python -m benchmarks.recorder_soak [--messages 300000] [--publishers 1] [--express]

A router, `services.recorder` (its own process, a client of the router, exactly as `hil run`
starts it) and `--publishers` publisher processes (clients too). Each publisher sends its share of
`--messages` plant/state payloads (a real heave_hil.PlantState, ~300 B, header.seq from 0 per
publisher, no gaps) as fast as BLOCK congestion control lets it: the recorder's intake sets the
pace, and nothing is dropped on the way. Prints numbers, asserts nothing:

* sustained messages/s: messages over the span of their MCAP log_time (the recorder's receive
  clock), and over the publishers' wall time;
* loss: every (boot, seq) read back from the file with the independent mcap reader;
* memory: the recorder's RSS (VmRSS) once ready, at the end of the stream, and the maximum
  sampled along it. Target (issue 3): >= 100 000 messages/s with no loss and bounded memory.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import zenoh

from benchmarks.proc import cpu_s, rss_kib
from hil.messages.fastpb import varint
from hil.messages.heave_hil_pb2 import HeaderOnly, PlantState
from hil.transport import keys
from hil.transport.config import ZenohEndpoints, make_zenoh_config
from hil.transport.router import RouterProcess

SESSION = "soak"
TOPIC = keys.topic(SESSION, "plant/state")
READY_TIMEOUT_S = 30.0


def sample_payload_tail() -> bytes:
    """A PlantState without its header, filled like a real one (the header goes in front per message)."""
    msg = PlantState(q=[0.1, 0.2, 0.3, 0.01], qd=[0.0] * 4, tool_local=[1.2, 0.9], tool_global=[1.2, 1.0],
                     u_applied=[0.1, -0.2, 0.05], spool=[0.1, -0.2, 0.05], p_piston=[9e6, 8e6, 7e6],
                     cylinder_position=[0.1, 0.2, 0.3], heave=0.1, heave_rate=0.2, heave_accel=0.3,
                     arm_state="ARMED", load_holding_open=True, payload_global=[1.2, 0.5])
    return msg.SerializeToString()


def publish(endpoint: str, n: int, boot: str, express: bool) -> int:
    """Child process: n messages, header.seq 0 .. n-1, BLOCK; prints one JSON line when done."""
    from hil.messages.heave_hil_pb2 import Header
    from hil.transport.node import Node

    tail = sample_payload_tail()
    # A Node, as every service has: liveliness, the clock queryable the recorder measures (else it
    # holds a sender's messages until it gives up on its clock), and the recorded-stream publisher
    # (Zenoh advanced publisher with its cache) with the lockstep QoS (BLOCK).
    with Node(SESSION, f"soak{boot}", ZenohEndpoints(mode="client", connect=(endpoint,)), time_mode="lockstep",
              boot=boot) as node:
        pub = node.publisher(TOPIC, control=express)
        print("publisher ready", flush=True)
        sys.stdin.readline()  # go
        start = time.perf_counter()
        for seq in range(n):
            hdr = Header(t=seq * 0.005, seq=seq, boot=boot, publish_time_ns=time.time_ns()).SerializeToString()
            pub.put(b"\x0a" + varint(len(hdr)) + hdr + tail)
        elapsed = time.perf_counter() - start
        print(json.dumps({"boot": boot, "n": n, "elapsed_s": elapsed}), flush=True)
        # Stay connected until told: closing a session at once can discard what it still queues to send.
        sys.stdin.readline()
    return 0


def recorder_count(session: zenoh.Session) -> int:
    for reply in session.get(keys.topic(SESSION, "recorder/progress"), timeout=2.0):
        if reply.ok is not None:
            topics = json.loads(reply.ok.payload.to_bytes())["topics"]
            return topics.get(TOPIC, [0, -1])[0]
    return -1


def soak(total: int, publishers: int, express: bool, out: Path, recorder_args: list[str]) -> dict:
    router = RouterProcess(["tcp/127.0.0.1:0"])
    endpoint = router.start()[0]
    procs: list[subprocess.Popen] = []
    rss: list[int] = []
    try:
        recorder = subprocess.Popen(
            [sys.executable, "-m", "services.recorder", "--session", SESSION, "--connect", endpoint, "--mode", "client",
             # real-time: not niced (in lockstep it yields the CPU to the loop, see services.recorder)
             "--time-mode", "real-time", "--scenario", "paper-c", "--out", str(out), *recorder_args],
            stdout=subprocess.PIPE, text=True)
        line = recorder.stdout.readline()
        if not line.startswith("ready"):
            raise RuntimeError(f"recorder did not start: {line!r}")
        rss_ready = rss_kib(recorder.pid) or 0
        share = [total // publishers + (1 if i < total % publishers else 0) for i in range(publishers)]
        for i, n in enumerate(share):
            procs.append(subprocess.Popen([sys.executable, "-m", "benchmarks.recorder_soak", "--role", "publish",
                                           "--endpoint", endpoint, "--n", str(n), "--boot", f"pub{i}"]
                                          + (["--express"] if express else []),
                                          stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True))
        for p in procs:
            if p.stdout.readline().strip() != "publisher ready":
                raise RuntimeError("a publisher did not start")
        with zenoh.open(make_zenoh_config(ZenohEndpoints(mode="client", connect=(endpoint,)))) as session:
            time.sleep(0.5)  # subscriber declarations propagate (a benchmark, not a test: no event to wait on)
            wall0 = time.perf_counter()
            pids = {"recorder": [recorder.pid], "publishers": [p.pid for p in procs], "router": [router.process.pid]}
            cpu0 = {role: sum(cpu_s(pid) or 0.0 for pid in group) for role, group in pids.items()}
            for p in procs:
                p.stdin.write("go\n")
                p.stdin.flush()
            done = 0
            deadline = time.monotonic() + 60.0 + total / 5000.0
            while time.monotonic() < deadline:
                rss.append(rss_kib(recorder.pid) or 0)
                done = recorder_count(session)
                if done >= total:
                    break
                time.sleep(0.5)
            wall = time.perf_counter() - wall0
            rss_end = rss_kib(recorder.pid) or 0
            cpu = {role: sum(cpu_s(pid) or 0.0 for pid in group) - cpu0[role] for role, group in pids.items()}
        results = [json.loads(p.stdout.readline()) for p in procs]
        for p in procs:
            p.stdin.write("close\n")
            p.stdin.flush()
        recorder.send_signal(signal.SIGTERM)
        recorder.wait(30)
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
        router.stop()
    return {"results": results, "wall_s": wall, "recorded_live": done, "rss_ready_kib": rss_ready,
            "rss_end_kib": rss_end, "rss_max_kib": max(rss + [rss_end]), "rss_samples": len(rss), "cpu_s": cpu}


def check_file(path: Path, expected: dict[str, int]) -> dict:
    from mcap.reader import make_reader

    seqs: dict[str, set] = {boot: set() for boot in expected}
    first_ns = last_ns = None
    scratch = HeaderOnly()
    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(topics=[TOPIC], log_time_order=False):
            scratch.ParseFromString(message.data)
            seqs.setdefault(scratch.header.boot, set()).add(scratch.header.seq)
            t = message.log_time
            first_ns = t if first_ns is None or t < first_ns else first_ns
            last_ns = t if last_ns is None or t > last_ns else last_ns
    missing = {boot: n - len(seqs[boot] & set(range(n))) for boot, n in expected.items()}
    count = sum(len(s) for s in seqs.values())
    return {"count": count, "missing": missing, "span_s": (last_ns - first_ns) / 1e9 if count > 1 else float("nan")}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--messages", type=int, default=300_000)
    p.add_argument("--publishers", type=int, default=1)
    p.add_argument("--express", action="store_true", help="publish express (no batching) instead of batched")
    p.add_argument("--recorder-arg", action="append", default=[], help="extra flag for services.recorder")
    p.add_argument("--keep", type=Path, default=None, help="keep the MCAP here")
    p.add_argument("--role", choices=("main", "publish"), default="main", help=argparse.SUPPRESS)
    p.add_argument("--endpoint", help=argparse.SUPPRESS)
    p.add_argument("--n", type=int, help=argparse.SUPPRESS)
    p.add_argument("--boot", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.role == "publish":
        return publish(args.endpoint, args.n, args.boot, args.express)
    with tempfile.TemporaryDirectory() as tmp:
        out = args.keep or Path(tmp) / "soak.mcap"
        r = soak(args.messages, args.publishers, args.express, out, args.recorder_arg)
        expected = {res["boot"]: res["n"] for res in r["results"]}
        f = check_file(out, expected)
        size_mb = out.stat().st_size / 1e6
    pub_s = max(res["elapsed_s"] for res in r["results"])
    lost = sum(f["missing"].values())
    print(f"recorder soak: {args.messages} messages from {args.publishers} publisher process(es) "
          f"({'express' if args.express else 'batched'}, BLOCK), {os.cpu_count()} CPUs")
    print(f"  sustained {f['count'] / f['span_s']:8.0f} messages/s over the recorder's receive span "
          f"({f['span_s']:.2f} s); publishers {args.messages / pub_s:8.0f} messages/s ({pub_s:.2f} s)")
    print(f"  in the file: {f['count']} messages, lost {lost} (by header seq per publisher), {size_mb:.1f} MB")
    print(f"  recorder RSS: ready {r['rss_ready_kib'] / 1024:.0f} MiB, end {r['rss_end_kib'] / 1024:.0f} MiB, "
          f"max {r['rss_max_kib'] / 1024:.0f} MiB ({r['rss_samples']} samples)")
    # CPU per message says what bounds the rate: the recorder alone, or the machine's cores shared by all.
    per_msg_us = {role: 1e6 * s / max(1, f["count"]) for role, s in r["cpu_s"].items()}
    total_us = sum(per_msg_us.values())
    print("  CPU per message: " + ", ".join(f"{role} {us:.1f} us" for role, us in per_msg_us.items())
          + f"; all {total_us:.1f} us")
    print(f"  bounds: the recorder's own CPU allows {1e6 / per_msg_us['recorder']:8.0f} messages/s on one core; "
          f"everything on {os.cpu_count()} cores {os.cpu_count() * 1e6 / total_us:8.0f} messages/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
