"""The Zenoh floor: a bare two-process ping-pong, the best any heave-hil exchange can do here.

    python -m benchmarks.zenoh_floor [--n 5000] [--runs 5] [--payload 150] [--low-latency]

Topologies: "peer" (two peers, explicit loopback endpoints) and "router" (both clients of a
Python router process). This process pings; a child process echoes every sample back.
Publishers use the real-time control QoS (DROP, express, REAL_TIME). Other benchmarks call
`measure_floor` to print the floor beside their own figure, measured in the same run.
"""
from __future__ import annotations

import argparse
import json
import os
import queue
import signal
import socket
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from typing import Literal

import zenoh

from hil.transport.config import ZenohEndpoints, make_zenoh_config
from hil.transport.qos import publisher_qos
from hil.transport.router import RouterProcess

Topology = Literal["peer", "router"]
PING_KEY = "bench/floor/ping"
PONG_KEY = "bench/floor/pong"
CONNECT_TIMEOUT_S = 15.0
REPLY_TIMEOUT_S = 2.0


def cores() -> dict[str, int]:
    return {"cpu_count": os.cpu_count() or 0, "usable_cores": len(os.sched_getaffinity(0))}


def _free_loopback_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _percentile(sorted_values: Sequence[float], fraction: float) -> float:
    index = min(len(sorted_values) - 1, max(0, round(fraction * (len(sorted_values) - 1))))
    return sorted_values[index]


def _one_run(publisher: zenoh.Publisher, pongs: queue.SimpleQueue, payload: bytes, n: int) -> dict[str, float]:
    rtts_ns: list[int] = []
    clock = time.perf_counter_ns  # one process: perf_counter differences are valid here
    start = clock()
    for _ in range(n):
        sent = clock()
        publisher.put(payload)
        pongs.get(timeout=REPLY_TIMEOUT_S)
        rtts_ns.append(clock() - sent)
    elapsed_s = (clock() - start) / 1e9
    rtts_us = sorted(r / 1e3 for r in rtts_ns)
    return {
        "round_trips_per_s": n / elapsed_s,
        "rtt_p50_us": _percentile(rtts_us, 0.50),
        "rtt_p99_us": _percentile(rtts_us, 0.99),
        "rtt_p999_us": _percentile(rtts_us, 0.999),
        "rtt_max_us": rtts_us[-1],
    }


def measure_floor(
    topology: Topology = "peer",
    n: int = 5000,
    payload_size: int = 150,
    *,
    runs: int = 5,
    warmup: int = 500,
    low_latency: bool = False,
    express: bool = True,
    echo_cpu: int | None = None,
) -> dict:
    """Ping-pong `n` round trips `runs` times; the figures are medians over the runs.

    express=False publishes with Zenoh's defaults (batched, DATA priority) instead of the
    control-path QoS. echo_cpu: the echo process's CPU (it inherits this process's scheduling).
    """
    if topology not in ("peer", "router"):
        raise ValueError(f"topology {topology!r}: expected 'peer' or 'router'")
    if n < 1 or runs < 1:
        raise ValueError(f"n={n}, runs={runs}: both must be at least 1")
    payload = bytes(range(256)) * (payload_size // 256) + bytes(range(payload_size % 256))
    router: RouterProcess | None = None
    child: subprocess.Popen | None = None
    try:
        if topology == "router":
            router = RouterProcess(["tcp/127.0.0.1:0"])
            endpoint = router.start()[0]
            ours = ZenohEndpoints(mode="client", connect=(endpoint,))
            theirs = ["--mode", "client", "--connect", endpoint]
        else:
            endpoint = f"tcp/127.0.0.1:{_free_loopback_port()}"
            ours = ZenohEndpoints(mode="peer", listen=(endpoint,))
            theirs = ["--mode", "peer", "--connect", endpoint]
        if low_latency:
            theirs.append("--low-latency")
        if not express:
            theirs.append("--no-express")
        with zenoh.open(make_zenoh_config(ours, low_latency=low_latency)) as session:
            pongs: queue.SimpleQueue = queue.SimpleQueue()
            subscriber = session.declare_subscriber(PONG_KEY, lambda sample: pongs.put(None))
            publisher = session.declare_publisher(PING_KEY, **_qos(express))
            child = subprocess.Popen([sys.executable, "-m", "benchmarks.zenoh_floor", "--role", "pong", *theirs,
                                      *(["--cpu", str(echo_cpu)] if echo_cpu is not None else [])])
            _wait_for_echo(publisher, pongs, payload, child)
            _one_run(publisher, pongs, payload, warmup)
            results = [_one_run(publisher, pongs, payload, n) for _ in range(runs)]
            del subscriber
    finally:
        if child is not None:
            child.terminate()
            try:
                child.wait(5)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()
        if router is not None:
            router.stop()
    summary = {name: statistics.median(r[name] for r in results) for name in results[0]}
    return {
        "topology": topology,
        "n": n,
        "runs": runs,
        "payload_size": payload_size,
        "low_latency": low_latency,
        "express": express,
        **summary,
        "per_run_round_trips_per_s": [round(r["round_trips_per_s"]) for r in results],
        **cores(),
    }


def _wait_for_echo(publisher: zenoh.Publisher, pongs: queue.SimpleQueue, payload: bytes,
                   child: subprocess.Popen) -> None:
    deadline = time.monotonic() + CONNECT_TIMEOUT_S
    while time.monotonic() < deadline:
        if child.poll() is not None:
            raise RuntimeError(f"echo process exited with {child.returncode}")
        publisher.put(payload)
        try:
            pongs.get(timeout=0.05)
        except queue.Empty:
            continue
        while True:  # drain late echoes of earlier probes
            try:
                pongs.get(timeout=0.2)
            except queue.Empty:
                return
    raise RuntimeError(f"no echo within {CONNECT_TIMEOUT_S} s")


def _qos(express: bool) -> dict:
    return publisher_qos("real-time", control=True) if express else {}


def place_self(cpu: int | None, priority: int | None) -> None:
    """Pin this process to `cpu` with SCHED_FIFO `priority`, before Zenoh starts, so that its threads inherit it."""
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})
    if priority is not None:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))


def loop_placement() -> dict[str, int] | None:
    """The CPUs the loop's plant and controller get here under --rt-priority, or None where this process
    may not use SCHED_FIFO (not root, no CAP_SYS_NICE)."""
    from hil.session.scheduling import default_cpus

    allowed = os.sched_getaffinity(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (OSError, AttributeError):
        return None
    return {name: default_cpus(name, allowed)[0] for name in ("plant", "controller")}


def measure_loop_floor(n: int = 3000, payload_size: int = 150, *, runs: int = 3) -> dict | None:
    """The peer floor placed as the real-time loop is: the ping process where the plant adapter runs and
    the echo where the controller runs, both SCHED_FIFO at the loop's priority. Both are children of this process (whose own Zenoh may be started already). None where
    SCHED_FIFO is refused."""
    from hil.session.scheduling import RT_PRIORITY

    cpus = loop_placement()
    if cpus is None:
        return None
    out = subprocess.run([sys.executable, "-m", "benchmarks.zenoh_floor", "--topology", "peer", "--n", str(n),
                          "--runs", str(runs), "--payload", str(payload_size), "--json",
                          "--cpu", str(cpus["plant"]), "--fifo", str(RT_PRIORITY),
                          "--echo-cpu", str(cpus["controller"])],
                         capture_output=True, text=True, timeout=120 + n * runs / 100)
    if out.returncode != 0:
        raise RuntimeError(f"loop floor failed: {out.stderr.strip().splitlines()[-1:]}")
    return {**json.loads(out.stdout.strip().splitlines()[-1]), "placement": cpus}


def _pong(mode: str, connect: list[str], low_latency: bool, express: bool) -> int:
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    endpoints = ZenohEndpoints(mode=mode, connect=tuple(connect))
    with zenoh.open(make_zenoh_config(endpoints, low_latency=low_latency)) as session:
        publisher = session.declare_publisher(PONG_KEY, **_qos(express))
        _subscriber = session.declare_subscriber(PING_KEY, lambda sample: publisher.put(sample.payload))
        while not stop.wait(1.0):
            pass
    return 0


def _format(result: dict) -> str:
    return (
        f"{result['topology']:>6}: {result['round_trips_per_s']:7.0f} round trips/s  RTT p50 "
        f"{result['rtt_p50_us']:6.0f} us  p99 {result['rtt_p99_us']:6.0f} us  p99.9 "
        f"{result['rtt_p999_us']:6.0f} us  (median of {result['runs']} x {result['n']}, "
        f"{result['payload_size']} B{', lowlatency' if result['low_latency'] else ''}"
        f"{'' if result['express'] else ', default QoS'}; "
        f"per run {result['per_run_round_trips_per_s']})"
    )


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--topology", choices=("peer", "router"), action="append")
    parser.add_argument("--n", type=int, default=5000, help="round trips per run")
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--payload", type=int, default=150, help="payload size in bytes")
    parser.add_argument("--low-latency", action="store_true", help="transport/unicast/lowlatency (QoS off)")
    parser.add_argument("--no-express", dest="express", action="store_false",
                        help="publish with Zenoh's default QoS instead of DROP + express + REAL_TIME")
    parser.add_argument("--json", action="store_true", help="print one JSON object per topology")
    parser.add_argument("--role", choices=("ping", "pong"), default="ping", help=argparse.SUPPRESS)
    parser.add_argument("--mode", default="peer", help=argparse.SUPPRESS)
    parser.add_argument("--connect", action="append", default=[], help=argparse.SUPPRESS)
    parser.add_argument("--cpu", type=int, default=None, help="pin this (the pinging) process to this CPU")
    parser.add_argument("--fifo", type=int, default=None, metavar="PRIORITY",
                        help="run both processes SCHED_FIFO at this priority")
    parser.add_argument("--echo-cpu", type=int, default=None, help="pin the echo process to this CPU")
    args = parser.parse_args(argv)
    place_self(args.cpu, args.fifo)
    if args.role == "pong":
        return _pong(args.mode, args.connect, args.low_latency, args.express)
    info = cores()
    if not args.json:
        print(f"zenoh floor: eclipse-zenoh, Python {sys.version.split()[0]}, "
              f"{info['usable_cores']} usable cores ({info['cpu_count']} CPUs)")
    for topology in args.topology or ["peer", "router"]:
        result = measure_floor(topology, args.n, args.payload, runs=args.runs,
                               low_latency=args.low_latency, express=args.express, echo_cpu=args.echo_cpu)
        print(json.dumps(result) if args.json else _format(result), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
