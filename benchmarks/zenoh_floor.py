"""The Zenoh floor: a bare two-process ping-pong, the best any heave-hil exchange can do here.

    python -m benchmarks.zenoh_floor [--n 5000] [--runs 5] [--payload 150] [--low-latency]

Topologies: "peer" (two peers, explicit loopback endpoints) and "router" (both clients of a
Python router process). This process pings; a child process echoes every sample back.
Publishers use the real-time control QoS (DROP, express, REAL_TIME). Other benchmarks call
`measure_floor` to print the floor beside their own figure, measured in the same run.

Three options add, one at a time, what the real-time loop's exchange has and the bare floor has not
(`--ladder` measures each step placed as the loop is, `measure_loop_ladder`):

* `--direct`: both callbacks run in Zenoh's receiving thread (`indirect=False`, the thread state kept),
  as the loop's control-path subscribers do; the RTT is stamped in the ping's callback;
* `--advanced`: both publishers are Zenoh advanced publishers with the cache and miss detection of a
  recorded stream (`hil.transport.recovery`), as plant/measurement and controller/command are;
* `--observer`: both peers are also clients of a router, and a third process behind it subscribes to both
  keys (an advanced subscriber with the hand-off, as the recorder's): every put goes to two places.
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
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import zenoh
import zenoh.ext as zext

from benchmarks.proc import RT_WAIT_S
from hil.session.processes import fifo_all_threads
from hil.session.rt_lease import RealTimeLease
from hil.session.scheduling import FEED_PRIORITY, RECORDER_PRIORITY
from hil.transport import recovery
from hil.transport.config import ZenohEndpoints, make_zenoh_config
from hil.transport.node import keep_thread_state_once
from hil.transport.qos import publisher_qos
from hil.transport.router import RouterProcess

Topology = Literal["peer", "router"]
PING_KEY = "bench/floor/ping"
PONG_KEY = "bench/floor/pong"
OBSERVED_KEY = "bench/floor/observed"  # the observer's one sample: it has the route to both keys
LOOP_RATE_HZ = 200.0  # the advanced publishers' cache is sized as a recorded stream's at this rate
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
        received = pongs.get(timeout=REPLY_TIMEOUT_S)
        rtts_ns.append((received if received is not None else clock()) - sent)
    elapsed_s = (clock() - start) / 1e9
    rtts_us = sorted(r / 1e3 for r in rtts_ns)
    return {
        "round_trips_per_s": n / elapsed_s,
        "rtt_p50_us": _percentile(rtts_us, 0.50),
        "rtt_p99_us": _percentile(rtts_us, 0.99),
        "rtt_p999_us": _percentile(rtts_us, 0.999),
        "rtt_max_us": rtts_us[-1],
    }


@dataclass(frozen=True)
class Extras:
    """What of the real-time loop's exchange a floor measurement adds (module docstring)."""

    direct: bool = False
    advanced: bool = False
    observer: bool = False

    def argv(self) -> list[str]:
        return [flag for flag, on in (("--direct", self.direct), ("--advanced", self.advanced),
                                      ("--observer", self.observer)) if on]

    def label(self) -> str:
        return "+".join(name for name in ("direct", "advanced", "observer") if getattr(self, name)) or "bare"


LADDER = (Extras(), Extras(direct=True), Extras(direct=True, advanced=True),
          Extras(direct=True, advanced=True, observer=True))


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
    extras: Extras = Extras(),
) -> dict:
    """Ping-pong `n` round trips `runs` times; the figures are medians over the runs.

    express=False publishes with Zenoh's defaults (batched, DATA priority) instead of the
    control-path QoS. echo_cpu: the echo process's CPU (it inherits this process's scheduling).
    extras: what of the loop's exchange to add (`Extras`; direct needs this process to end with os._exit).
    """
    if topology not in ("peer", "router"):
        raise ValueError(f"topology {topology!r}: expected 'peer' or 'router'")
    if n < 1 or runs < 1:
        raise ValueError(f"n={n}, runs={runs}: both must be at least 1")
    if extras.observer and topology != "peer":
        raise ValueError("--observer: only with the peer topology (the router one has its router already)")
    payload = bytes(range(256)) * (payload_size // 256) + bytes(range(payload_size % 256))
    router: RouterProcess | None = None
    children: list[subprocess.Popen] = []
    try:
        if topology == "router" or extras.observer:
            router = RouterProcess(["tcp/127.0.0.1:0"])
            router_endpoint = router.start()[0]
            _unpin_below(router.process.pid, FEED_PRIORITY)
        if topology == "router":
            ours = ZenohEndpoints(mode="client", connect=(router_endpoint,))
            theirs = ["--mode", "client", "--connect", router_endpoint]
        else:
            endpoint = f"tcp/127.0.0.1:{_free_loopback_port()}"
            behind = (router_endpoint,) if extras.observer else ()
            ours = ZenohEndpoints(mode="peer", listen=(endpoint,), connect=behind)
            theirs = ["--mode", "peer", "--connect", endpoint, *(a for ep in behind for a in ("--connect", ep))]
        if low_latency:
            theirs.append("--low-latency")
        if not express:
            theirs.append("--no-express")
        theirs += [flag for flag in extras.argv() if flag != "--observer"]
        with zenoh.open(make_zenoh_config(ours, low_latency=low_latency)) as session:
            pongs: queue.SimpleQueue = queue.SimpleQueue()
            if extras.direct:
                def on_pong(sample: zenoh.Sample, clock=time.perf_counter_ns) -> None:
                    received = clock()
                    keep_thread_state_once()
                    pongs.put(received)

                subscriber = session.declare_subscriber(PONG_KEY, zenoh.handlers.Callback(on_pong, indirect=False))
            else:
                subscriber = session.declare_subscriber(PONG_KEY, lambda sample: pongs.put(None))
            publisher = _publisher(session, PING_KEY, express, extras.advanced)
            observed = threading.Event()
            _observed = session.declare_subscriber(OBSERVED_KEY, lambda sample: observed.set())
            children.append(subprocess.Popen([sys.executable, "-m", "benchmarks.zenoh_floor", "--role", "pong", *theirs,
                                              *(["--cpu", str(echo_cpu)] if echo_cpu is not None else [])]))
            if extras.observer:
                observer_argv = ["--role", "observer", "--mode", "client", "--connect", router_endpoint,
                                 *(["--advanced"] if extras.advanced else [])]
                if os.sched_getscheduler(0) == os.SCHED_FIFO:
                    observer_argv += ["--fifo", str(RECORDER_PRIORITY)]
                children.append(subprocess.Popen([sys.executable, "-m", "benchmarks.zenoh_floor", *observer_argv]))
            _wait_for_echo(publisher, pongs, payload, children, observed if extras.observer else None)
            _one_run(publisher, pongs, payload, warmup)
            results = [_one_run(publisher, pongs, payload, n) for _ in range(runs)]
            del subscriber, _observed
    finally:
        for child in children:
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
        "extras": extras.label(),
        "n": n,
        "runs": runs,
        "payload_size": payload_size,
        "low_latency": low_latency,
        "express": express,
        **summary,
        "per_run_round_trips_per_s": [round(r["round_trips_per_s"]) for r in results],
        **cores(),
    }


def _publisher(session: zenoh.Session, key: str, express: bool, advanced: bool):
    if not advanced:
        return session.declare_publisher(key, **_qos(express))
    return zext.declare_advanced_publisher(
        session, key, **_qos(express), cache=zext.CacheConfig(recovery.cache_samples(LOOP_RATE_HZ)),
        sample_miss_detection=zext.MissDetectionConfig(heartbeat=None, sporadic_heartbeat=recovery.HEARTBEAT_PERIOD_S),
        publisher_detection=True)


def _unpin_below(pid: int, priority: int) -> None:
    """A helper process started from a pinned SCHED_FIFO ping: every CPU, and `priority` (off the exchange,
    as hil run's router is), so it never takes the CPU the ping or the echo runs on first."""
    if os.sched_getscheduler(0) != os.SCHED_FIFO:
        return
    every_cpu = set(range(os.cpu_count() or 1))
    for task in Path(f"/proc/{pid}/task").iterdir():
        os.sched_setaffinity(int(task.name), every_cpu)
    fifo_all_threads(pid, priority)


def _wait_for_echo(publisher, pongs: queue.SimpleQueue, payload: bytes, children: list[subprocess.Popen],
                   observed: threading.Event | None) -> None:
    """Probe until the echo answers (and the observer, if any, has seen both keys), then drain."""
    deadline = time.monotonic() + CONNECT_TIMEOUT_S
    while time.monotonic() < deadline:
        for child in children:
            if child.poll() is not None:
                raise RuntimeError(f"helper process {child.args[4]} exited with {child.returncode}")
        publisher.put(payload)
        try:
            pongs.get(timeout=0.05)
        except queue.Empty:
            continue
        if observed is not None and not observed.is_set():
            continue
        while True:  # drain late echoes of earlier probes
            try:
                pongs.get(timeout=0.2)
            except queue.Empty:
                return
    raise RuntimeError(f"no echo{' or observer' if observed is not None else ''} within {CONNECT_TIMEOUT_S} s")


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


def measure_loop_floor(n: int = 3000, payload_size: int = 150, *, runs: int = 3,
                       extras: Extras = Extras()) -> dict | None:
    """The peer floor placed as the real-time loop is: the ping process where the plant adapter runs and
    the echo where the controller runs, both SCHED_FIFO at the loop's priority. Both are children of this
    process (whose own Zenoh may be started already). None where SCHED_FIFO is refused."""
    from hil.session.scheduling import RT_PRIORITY

    cpus = loop_placement()
    if cpus is None:
        return None
    with RealTimeLease("zenoh-floor").acquire(RT_WAIT_S):  # SCHED_FIFO at the loop's priority: not beside a session
        out = _run_placed_floor(n, payload_size, runs, extras, cpus, RT_PRIORITY)
    if out.returncode != 0:
        raise RuntimeError(f"loop floor failed: {out.stderr.strip().splitlines()[-1:]}")
    return {**json.loads(out.stdout.strip().splitlines()[-1]), "placement": cpus}


def _run_placed_floor(n: int, payload_size: int, runs: int, extras: Extras, cpus: dict[str, int],
                      priority: int) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "benchmarks.zenoh_floor", "--topology", "peer", "--n", str(n),
                          "--runs", str(runs), "--payload", str(payload_size), "--json",
                          "--cpu", str(cpus["plant"]), "--fifo", str(priority),
                          "--echo-cpu", str(cpus["controller"]), *extras.argv()],
                         capture_output=True, text=True, timeout=120 + n * runs / 100)


def measure_loop_ladder(n: int = 3000, payload_size: int = 150, *, runs: int = 3) -> list[dict] | None:
    """`measure_loop_floor` for each step of LADDER: what each of the loop's additions costs, in one run."""
    ladder = [measure_loop_floor(n, payload_size, runs=runs, extras=extras) for extras in LADDER]
    return None if any(step is None for step in ladder) else ladder


def _pong(mode: str, connect: list[str], low_latency: bool, express: bool, extras: Extras) -> int:
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    endpoints = ZenohEndpoints(mode=mode, connect=tuple(connect))
    with zenoh.open(make_zenoh_config(endpoints, low_latency=low_latency)) as session:
        publisher = _publisher(session, PONG_KEY, express, extras.advanced)
        if extras.direct:
            def echo(sample: zenoh.Sample) -> None:
                keep_thread_state_once()
                publisher.put(sample.payload)

            _subscriber = session.declare_subscriber(PING_KEY, zenoh.handlers.Callback(echo, indirect=False))
        else:
            _subscriber = session.declare_subscriber(PING_KEY, lambda sample: publisher.put(sample.payload))
        while not stop.wait(1.0):
            pass
    sys.stdout.flush()
    os._exit(0)  # a thread state kept by a direct callback must not meet the interpreter's finalization


def _observe(connect: list[str], advanced: bool) -> int:
    """The recorder's part: a client of the router taking both keys, once with the hand-off to a Python
    thread; says once on OBSERVED_KEY that both have reached it."""
    os.sched_setaffinity(0, set(range(os.cpu_count() or 1)))
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    seen: set[str] = set()
    with zenoh.open(make_zenoh_config(ZenohEndpoints(mode="client", connect=tuple(connect)))) as session:
        def on_sample(sample: zenoh.Sample) -> None:
            if len(seen) < 2:
                seen.add(str(sample.key_expr))
                if len(seen) == 2:
                    session.put(OBSERVED_KEY, b"")

        if advanced:
            _subscriber = recovery.declare_subscriber(session, "bench/floor/p$*ng", on_sample)
        else:
            _subscriber = session.declare_subscriber("bench/floor/p$*ng", on_sample)
        while not stop.wait(1.0):
            pass
    return 0


def _format(result: dict) -> str:
    return (
        f"{result['topology']:>6} {result.get('extras', 'bare'):>24}: {result['round_trips_per_s']:7.0f} round trips/s  RTT p50 "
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
    parser.add_argument("--direct", action="store_true", help="callbacks in Zenoh's receiving thread (module docstring)")
    parser.add_argument("--advanced", action="store_true", help="advanced publishers with a recorded stream's cache")
    parser.add_argument("--observer", action="store_true", help="a router and a third process taking both keys")
    parser.add_argument("--ladder", action="store_true",
                        help="placed as the loop is (SCHED_FIFO, pinned): bare, then each of the loop's additions")
    parser.add_argument("--role", choices=("ping", "pong", "observer"), default="ping", help=argparse.SUPPRESS)
    parser.add_argument("--mode", default="peer", help=argparse.SUPPRESS)
    parser.add_argument("--connect", action="append", default=[], help=argparse.SUPPRESS)
    parser.add_argument("--cpu", type=int, default=None, help="pin this (the pinging) process to this CPU")
    parser.add_argument("--fifo", type=int, default=None, metavar="PRIORITY",
                        help="run both processes SCHED_FIFO at this priority")
    parser.add_argument("--echo-cpu", type=int, default=None, help="pin the echo process to this CPU")
    args = parser.parse_args(argv)
    extras = Extras(direct=args.direct, advanced=args.advanced, observer=args.observer)
    place_self(args.cpu, args.fifo)
    if args.role == "pong":
        return _pong(args.mode, args.connect, args.low_latency, args.express, extras)
    if args.role == "observer":
        return _observe(args.connect, args.advanced)
    info = cores()
    if not args.json:
        print(f"zenoh floor: eclipse-zenoh, Python {sys.version.split()[0]}, "
              f"{info['usable_cores']} usable cores ({info['cpu_count']} CPUs)")
    if args.ladder:
        ladder = measure_loop_ladder(args.n, args.payload, runs=args.runs)
        if ladder is None:
            print("zenoh floor: --ladder needs SCHED_FIFO (root or CAP_SYS_NICE)", file=sys.stderr)
            return 1
        for step in ladder:
            print(json.dumps(step) if args.json else _format(step), flush=True)
        return 0
    for topology in args.topology or ["peer", "router"]:
        result = measure_floor(topology, args.n, args.payload, runs=args.runs, low_latency=args.low_latency,
                               express=args.express, echo_cpu=args.echo_cpu, extras=extras)
        print(json.dumps(result) if args.json else _format(result), flush=True)
    if extras.direct:
        sys.stdout.flush()
        os._exit(0)  # a thread state kept by a direct callback must not meet the interpreter's finalization
    return 0


if __name__ == "__main__":
    sys.exit(main())
