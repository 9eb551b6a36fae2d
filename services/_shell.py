"""What every service process shares: flags, the Zenoh node, events, health, shutdown.

A service is `python -m services.<name> --session S --connect E --mode client
--time-mode lockstep|real-time --scenario NAME [--set KEY=VALUE ...]`. It builds the same
`SessionSetup` as `hil sim` from the scenario, opens a `Node`, declares its subscribers, then
a readiness token ``hil/<session>/@ready/<service>`` (declared after the subscribers on the
same link, so a runner that sees it knows the router routes to them), and runs its loop until
SIGTERM. Health (`<service>/health`, 2 Hz) and events (`hil/<session>/events`) go out from here.
"""
from __future__ import annotations

import argparse
import faulthandler
import gc
import logging
import os
import signal
import statistics
import sys
import threading
import time
import uuid
from dataclasses import dataclass, field

from hil.messages import codec
from hil.messages.heave_hil_pb2 import Header, HeaderOnly, Health, SessionStart, ValveCommand
from hil.plant.faults import StreamFaults, describe_stream_fault
from hil.scenario import events
from hil.scenario.build import SessionSetup, build
from hil.scenario.schema import EventSpec, load_scenario
from hil.messages.throttle import EventThrottle
from hil.session.heartbeat import preparing
from hil.session.scheduling import AUTO_CPU, default_cpus, thread_priority
from hil.session.lockstep import Timeouts
from hil.session.processes import answer_stack_requests
from hil.transport import keys
from hil.transport.config import add_common_flags, endpoints_from_args
from hil.transport.node import Node

READY_CHUNK = "@ready"
# Test hook: hosts on one kernel share a clock, so a test shifts one service's clock with
# HIL_FAKE_CLOCK_OFFSET_NS="controller=250000000[,platform=-3000000]": its headers, clock replies and
# receive times, not its loop's schedule (the real-time plant adapter, which times commands against
# that schedule, is not a subject for it).
FAKE_CLOCK_ENV = "HIL_FAKE_CLOCK_OFFSET_NS"
HEALTH_PERIOD_S = 0.5
STOP_LIMIT_S = 5.0  # a loop service still running this long after SIGTERM exits (the runner waits 10 s)
REFUSAL_EVENT_EVERY_S = 1.0  # invalid_input events per stream at most this often (each refusal is counted)
REAL_TIME_SWITCH_INTERVAL_S = 0.0002

log = logging.getLogger("services")


def hear_stop_signals(on_stop) -> None:
    """Call on_stop (from a thread of its own) when SIGTERM or SIGINT arrives.

    A Python signal handler runs only when the main thread next executes Python code; a main thread
    blocked inside a native call that released the GIL (a Zenoh put under congestion control, say), or
    waiting without a timeout when the kernel gave the signal to another thread, would hold the stop off
    until the runner's SIGKILL. The interpreter's C handler writes each signal's number to a wakeup fd at
    once, in whichever thread it runs, so this reader hears it as soon as it gets the GIL. A service
    uses no asyncio, whose signal handling would take the wakeup fd over (checked: set_wakeup_fd returns
    the fd it replaces)."""
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)
    replaced = signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)
    if replaced != -1:  # someone else listened there: they would no longer hear their signals
        raise RuntimeError(f"hear_stop_signals: the wakeup fd was taken already (fd {replaced})")
    stops = {signal.SIGTERM, signal.SIGINT}

    def listen() -> None:
        while True:
            got = os.read(read_fd, 64)
            if not got:
                return
            if stops.intersection(got):
                on_stop()

    threading.Thread(target=listen, name="stop-signal", daemon=True).start()


def ready_prefix(session: str) -> str:
    return f"{keys.session_prefix(session)}/{READY_CHUNK}"


def fake_clock_offset_ns(service: str, spec: str | None) -> int:
    """The offset `spec` (FAKE_CLOCK_ENV's value) gives `service`; 0 if it names it not."""
    for item in (spec or "").split(","):
        name, _, value = item.partition("=")
        if name.strip() == service:
            try:
                return int(value)
            except ValueError:
                raise SystemExit(f"{FAKE_CLOCK_ENV}: {item!r}: expected service=integer nanoseconds") from None
    return 0


def parser(prog: str, description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog, description=description)
    add_common_flags(p)
    p.add_argument("--time-mode", choices=("lockstep", "real-time"), default="lockstep")
    p.add_argument("--scenario", default="paper-c", help="shipped scenario name or TOML file")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scenario override")
    p.add_argument("--tick-timeout-s", type=float, default=2.0,
                   help="lockstep: the base wait for a tick's input before an alarm (see hil.session.lockstep.Timeouts)")
    p.add_argument("--t0-ns", type=int, default=None,
                   help="real-time: Unix ns of session time 0 (shared by every service of the session)")
    p.add_argument("--out", default=None, help="recorder: the MCAP file to write")
    p.add_argument("--clock-alarm-ms", type=float, default=5.0,
                   help="recorder: alarm when a sender's clock-offset uncertainty (RTT/2) passes this")
    p.add_argument("--lease-ms", type=int, default=None, help="Zenoh link lease")
    p.add_argument("--rt-priority", type=int, default=None, metavar="PRIO",
                   help="real-time: ask for SCHED_FIFO at this priority (1-99) before Zenoh starts its threads")
    p.add_argument("--cpu", type=_cpu_flag, action="append", default=[], metavar="N",
                   help="real-time: pin the process to these CPUs (repeatable); 'auto': by hil.session.scheduling's "
                        "rule on this host's CPUs")
    return p


def _cpu_flag(text: str) -> int | str:
    if text == AUTO_CPU:
        return text
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a CPU number or {AUTO_CPU!r}") from None


def resolve_cpus(service: str, asked: list[int | str]) -> list[int]:
    """--cpu values as CPU numbers: 'auto' is the scheduling rule's choice among this process's CPUs."""
    if AUTO_CPU in asked:
        return default_cpus(service, os.sched_getaffinity(0))
    return [int(c) for c in asked]


def apply_rt_priority(priority: int | None, cpus: list[int]) -> list[str]:
    """SCHED_FIFO and CPU pinning, for every thread of this process (Zenoh's too), where the OS allows.

    Called once start-up work (imports, setup, warm-up) is done: a FIFO process busy starting up
    would starve other real-time processes on its CPU. Returns one line per thing refused.
    """
    problems: list[str] = []
    try:
        threads = [int(task) for task in os.listdir("/proc/self/task")]
    except OSError:
        threads = [0]
    python_names = {t.native_id: t.name for t in threading.enumerate()}
    for tid in threads:
        if cpus:
            try:
                os.sched_setaffinity(tid, set(cpus))
            except (OSError, ValueError) as exc:
                problems.append(f"CPU pinning to {cpus} refused: {exc}")
                cpus = []
        if priority is not None:
            try:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(thread_priority(priority, python_names.get(tid))))
            except (OSError, ValueError, AttributeError) as exc:
                problems.append(f"SCHED_FIFO priority {priority} refused: {exc}")
                priority = None
    return problems


@dataclass
class HealthCounters:
    exec_s: list[float] = field(default_factory=list)  # loop body times since the last report
    starts: list[float] = field(default_factory=list)  # loop start times (monotonic) since the last report
    overruns: int = 0
    rejected_inputs: int = 0
    seq_gaps: int = 0
    drops: int = 0


class Service:
    """One service process: setup, node, events, health, stop flag."""

    def __init__(self, name: str, args: argparse.Namespace):
        self.name = name
        self.args = args
        self.loaded = load_scenario(args.scenario, args.set)
        with preparing(name, "building the session's setup (envelope checks over the whole duration)"):
            self.setup: SessionSetup = build(self.loaded)  # ~9 s per simulated hour here
        self.session = args.session
        self.time_mode = args.time_mode
        self.timeouts = Timeouts(args.tick_timeout_s)
        self.boot = uuid.uuid4().hex[:12]
        self.rt_problems: list[str] = []
        offset_ns = fake_clock_offset_ns(name, os.environ.get(FAKE_CLOCK_ENV))
        # the clock of every stamp this service sends (equal to time.time_ns unless a test shifts it)
        self.clock_ns = time.time_ns if not offset_ns else (lambda: time.time_ns() + offset_ns)
        self.node = Node(self.session, name, endpoints_from_args(args), time_mode=args.time_mode,
                         lease_ms=args.lease_ms, clock_ns=self.clock_ns, boot=self.boot)
        self.stop = threading.Event()
        self.health = HealthCounters()
        self._health_lock = threading.Lock()
        self._event_seq = 0
        self._exited = threading.Event()  # main_of is about to _exit (the stop limit stands down)
        self._stop_signal_lock = threading.Lock()
        self._stop_signal_heard = False  # shutdown() ran (it may be heard from two threads)
        self._refused: dict[str, int] = {}  # stream -> inputs refused (Service.refuse)
        self._throttle = EventThrottle()  # invalid_input events: one per second of session time
        self._refused_said: dict[str, float] = {}  # stream -> monotonic s of its last invalid_input event
        self._health_seq = 0
        self.now_s = 0.0  # session time of the loop (for headers of health/events)
        self.period_s = self.setup.control_dt_s
        self._threads: list[threading.Thread] = []
        self.mailboxes: list = []  # hil.session.lockstep.Mailbox objects a shutdown must wake
        kill_tick = events.kill_tick(self.loaded, name, self.period_s)
        self._kill_at_s = None if kill_tick is None else kill_tick * self.period_s

    # -- life cycle ----------------------------------------------------------------------
    def open(self) -> None:
        self.node.open()
        self._events_pub = self.node.publisher(keys.events_key(self.session))
        self._health_pub = self.node.publisher(self.node.key("health"))
        for signum in (signal.SIGTERM, signal.SIGINT):
            signal.signal(signum, lambda *_: self.shutdown())
        hear_stop_signals(self.shutdown)

    def shutdown(self) -> None:
        """SIGTERM: stop the loop, and wake any wait on a mailbox. Never blocks the main thread: a lockstep
        join runs its callback under its lock, and a callback's BLOCK put to a peer that is leaving too can
        hold that lock for seconds (seen once in 5 suites, mesh layout: the platform killed after 10 s).

        Heard twice for one signal (hear_stop_signals, then the Python handler): the first one acts. The
        stop limit starts on the signal even when the loop had already stopped by itself: a close that
        hangs after it is still bounded."""
        with self._stop_signal_lock:
            if self._stop_signal_heard:
                return
            self._stop_signal_heard = True
        self.stop.set()
        threading.Thread(target=self._interrupt_mailboxes, name="shutdown", daemon=True).start()
        if self.name != "recorder":  # the recorder's file closes in its own time; the others must go
            threading.Thread(target=self._exit_if_stuck, name="stop-limit", daemon=True).start()

    def _interrupt_mailboxes(self) -> None:
        for box in self.mailboxes:
            box.interrupt("shutdown")

    def _exit_if_stuck(self) -> None:
        """STOP_LIMIT_S after the stop signal and still here: say where it is stuck, and leave (the runner
        would SIGKILL it at its own, longer, limit anyway)."""
        if self._exited.wait(STOP_LIMIT_S):
            return
        print(f"{self.name}: not stopped {STOP_LIMIT_S:g} s after the stop signal; exiting (stuck threads below)",
              file=sys.stderr, flush=True)
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        sys.stderr.flush()
        os._exit(0)

    def declare_ready(self) -> None:
        t = threading.Thread(target=self._health_loop, name="health", daemon=True)
        t.start()
        self._threads.append(t)
        self.event("service_started", f"{self.name} boot {self.boot}, time mode {self.time_mode}")
        if self.time_mode == "real-time":
            # Everything built so far (modules, setup, warm-up) leaves the collector's view: a full
            # collection over it would stall the loop for many milliseconds.
            gc.collect()
            gc.freeze()
            # A Zenoh callback waiting for the GIL gets it within 0.2 ms, not Python's default 5 ms.
            sys.setswitchinterval(REAL_TIME_SWITCH_INTERVAL_S)
        if self.time_mode == "real-time" and (self.args.rt_priority is not None or self.args.cpu):
            self.rt_problems = apply_rt_priority(self.args.rt_priority, resolve_cpus(self.name, self.args.cpu))
            rt = "; ".join(self.rt_problems) if self.rt_problems else (
                f"SCHED_FIFO {self.args.rt_priority}" if self.args.rt_priority is not None else "normal scheduling")
            rt += f", CPUs {sorted(os.sched_getaffinity(0))}"
            self.event("info", f"{self.name} real-time scheduling: {rt}")
            print(f"rt {self.name}: {rt}", file=sys.stderr, flush=True)
        # Ready last: the collection and the scheduling change above stall this process for a
        # moment, which must happen before the runner picks session time 0, not after.
        token = self.node.session.liveliness().declare_token(f"{ready_prefix(self.session)}/{self.name}")
        self.node._declared.append(token)
        print(f"ready {self.name}", flush=True)

    def close(self) -> None:
        self.stop.set()
        try:
            self.event("service_stopped", f"{self.name} boot {self.boot} stopping")
        except Exception:  # shutting down: telemetry never blocks the exit
            pass
        self.node.close()

    # -- helpers -------------------------------------------------------------------------
    def header(self, t_s: float, seq: int, stream: str) -> bytes:
        """The encoded Header of a message on `stream` ("<service>/<stream>")."""
        return codec.header(t_s, seq, self.boot, self.clock_ns(), stream)

    def header_prefix(self, t_s: float, seq: int) -> bytes:
        """A Header without its stream, for several streams of one period (+ codec.stream_field(name))."""
        return codec.header_prefix(t_s, seq, self.boot, self.clock_ns())

    def header_msg(self, t_s: float, seq: int, stream: str) -> Header:
        """A Header message, for messages built here rather than in hil.messages.codec (Tick, Health)."""
        return Header(t=t_s, seq=seq, boot=self.boot, publish_time_ns=self.clock_ns(), stream=stream)

    def event(self, kind: str, detail: str, t_s: float | None = None) -> None:
        if not self._throttle.admit(kind, self.now_s if t_s is None else t_s):  # a flood: counted, not said
            return
        self._events_pub.put(self.event_payload(kind, detail, t_s))
        log.info("%s event %s: %s", self.name, kind, detail)

    def event_payload(self, kind: str, detail: str, t_s: float | None = None) -> bytes:
        """The next event of this service, encoded (for a recorder that writes its own straight to the file)."""
        t = self.now_s if t_s is None else t_s
        payload = codec.event(self.header(t, self._event_seq, "events"), self.name, kind, detail)
        self._event_seq += 1
        return payload

    def die_if_due(self, t_s: float) -> None:
        """A scenario's kill event for this service: SIGKILL at its tick, as a crash would (no clean-up)."""
        if self._kill_at_s is not None and t_s >= self._kill_at_s - 1e-9 * self.period_s:
            self.event("fault", f"{self.name} killed at t = {t_s:.4f} s (scenario kill event)", t_s)
            sys.stderr.write(f"{self.name}: killed by the scenario's kill event at t = {t_s:.4f} s\n")
            sys.stderr.flush()
            # Close the Zenoh session first: that sends what is still queued (a SIGKILL right after a put
            # loses it). Measured enough for one event, not for a deep BLOCK backlog (recorder_soak lost
            # queued samples that way); bounded, like every close here.
            closer = threading.Thread(target=self.node.close, daemon=True)
            closer.start()
            closer.join(CLOSE_TIMEOUT_S)
            os.kill(os.getpid(), signal.SIGKILL)

    def publisher_with_faults(self, publisher, stream: str):
        """`publisher`, or a wrapper playing the scenario's faults on `stream` (hil.plant.faults.StreamFaults)."""
        faults = StreamFaults(self.setup.scenario.events, stream, self.period_s, self.setup.scenario.seed,
                              lockstep=self.time_mode == "lockstep")
        return FaultyPublisher(self, publisher, faults, stream) if faults else publisher

    def record_loop(self, start_mono: float, exec_s: float, deadline_s: float | None = None) -> None:
        with self._health_lock:
            self.health.exec_s.append(exec_s)
            self.health.starts.append(start_mono)
            if deadline_s is not None and exec_s > deadline_s:
                self.health.overruns += 1

    def refuse(self, stream: str, why: str, t_s: float | None = None) -> None:
        """An input refused (hil.messages.codec.BadInput): counted in health; an invalid_input event at
        most once a second per stream, with the count so far, so a flood cannot flood the log."""
        with self._health_lock:
            self.health.rejected_inputs += 1
            n = self._refused[stream] = self._refused.get(stream, 0) + 1
            now = time.monotonic()
            due = now >= self._refused_said.get(stream, -1e9) + REFUSAL_EVENT_EVERY_S
            if due:
                self._refused_said[stream] = now
        if due:
            self.event("invalid_input", f"{stream} refused ({n} so far): {why}", t_s)

    def count(self, what: str, n: int = 1) -> None:
        if not n:  # the common case on every input (no seq gap): no lock taken
            return
        with self._health_lock:
            setattr(self.health, what, getattr(self.health, what) + n)

    def _health_loop(self) -> None:
        while not self.stop.wait(HEALTH_PERIOD_S):
            try:
                self._publish_health()
            except Exception:
                log.exception("%s: health publish failed", self.name)

    def _publish_health(self) -> None:
        with self._health_lock:
            h = self.health
            exec_s, starts = h.exec_s, h.starts
            h.exec_s, h.starts = [], []
            counters = (h.overruns, h.rejected_inputs, h.seq_gaps, h.drops)
        msg = Health(service=self.name)
        msg.header.ParseFromString(self.header(self.now_s, self._health_seq, f"{self.name}/health"))
        self._health_seq += 1
        if exec_s:
            msg.loop_exec_p50_s = statistics.median(exec_s)
            msg.loop_exec_max_s = max(exec_s)
        if len(starts) > 1:
            periods = [b - a for a, b in zip(starts, starts[1:])]
            jitter = sorted(abs(p - self.period_s) for p in periods)
            msg.period_jitter_p99_s = jitter[min(len(jitter) - 1, int(0.99 * (len(jitter) - 1)))]
            msg.rate_hz = (len(starts) - 1) / (starts[-1] - starts[0]) if starts[-1] > starts[0] else 0.0
        msg.overruns, msg.rejected_inputs, msg.seq_gaps, msg.drops = counters
        self._health_pub.put(msg.SerializeToString())


def on_start(svc: Service, r, take) -> None:
    """The runner's session start as an input takes it (hil.messages.codec.message_in), else refused."""
    try:
        msg = codec.message_in(r.payload, "runner/start", SessionStart)
    except codec.BadInput as exc:
        svc.refuse("runner/start", str(exc))
        return
    take(msg)


class FaultyPublisher:
    """A publisher that plays a stream's planned faults: sample k goes out as the payload of an earlier
    sample under seq k (latency, jitter, a lockstep dropout), or not at all (a real-time dropout)."""

    def __init__(self, svc: Service, publisher, faults: StreamFaults, stream: str):
        self.svc, self.publisher, self.faults, self.stream = svc, publisher, faults, stream
        self.recent: dict[int, bytes] = {}  # seq -> payload, as far back as the longest delay
        self.in_fault: EventSpec | None = None

    def put(self, payload: bytes) -> None:
        header = HeaderOnly.FromString(payload).header
        k = header.seq
        self.recent[k] = payload
        for old in [seq for seq in self.recent if seq < k - self.faults.max_delay_ticks and seq != self.faults.last_sent]:
            del self.recent[old]  # what no delay reaches back to, except a lockstep dropout's held payload
        active = self.faults.active(header.t)
        if active is not self.in_fault:  # one event as each fault window opens and closes
            what = describe_stream_fault(active or self.in_fault)
            self.svc.event("fault", f"{what}: {'begins' if active else 'ends'} at t = {header.t:.4f} s", header.t)
            self.in_fault = active
        out = self.faults.outgoing(k, header.t)
        if not out.send:
            self.svc.count("drops")
            return
        if out.source == k:
            self.publisher.put(payload)
            return
        # The earlier payload under this sample's seq (a second header field merges over the first).
        restamp = HeaderOnly(header=Header(seq=k, publish_time_ns=time.time_ns())).SerializeToString()
        if self.stream == "controller/command":  # ... answering this tick's measurement (the lockstep ack)
            restamp += ValveCommand(measurement_seq=ValveCommand.FromString(payload).measurement_seq).SerializeToString()
        self.publisher.put(self.recent.get(out.source, payload) + restamp)


class SeqTracker:
    """Counts gaps in an input stream's header.seq (per sender boot)."""

    def __init__(self) -> None:
        self.boot = None
        self.last: int | None = None

    def gaps(self, boot: str, seq: int) -> int:
        if boot != self.boot:
            self.boot, self.last = boot, seq
            return 0
        missing = seq - self.last - 1 if self.last is not None and seq > self.last + 1 else 0
        self.last = seq
        return missing


CLOSE_TIMEOUT_S = 1.5


def main_of(name: str, description: str, run, *, module: str | None = None, add_flags=None, validate=None,
            argv: list[str] | None = None) -> None:
    """`python -m services.<module>`: parse, open, run until SIGTERM, close; exit 0 on a clean stop.

    add_flags(parser): a service's own flags; validate(args): a ValueError naming a bad flag, said in one
    line with exit status 2 before anything opens."""
    # First: the runner's last look before a SIGKILL (hil.session.processes.dump_stacks), whatever the service
    # is doing then, building its setup included: every thread's stack, on stderr.
    answer_stack_requests()
    logging.basicConfig(level=logging.WARNING, stream=sys.stderr, format=f"{name}: %(levelname)s %(message)s")
    p = parser(f"services.{module or name}", description)
    if add_flags is not None:
        add_flags(p)
    args = p.parse_args(argv)
    if validate is not None:
        try:
            validate(args)
        except ValueError as exc:
            print(f"{name}: {exc}", file=sys.stderr, flush=True)
            sys.exit(2)
    service = Service(name, args)
    service.open()
    try:
        run(service)
    finally:
        # Bounded: a Zenoh close waiting on a peer that already left must not outlive the runner's
        # stop timeout (seen in the all-peer layout). Files are closed in run(), before this.
        closer = threading.Thread(target=service.close, daemon=True)
        closer.start()
        closer.join(CLOSE_TIMEOUT_S)
        if closer.is_alive():
            print(f"{name}: the Zenoh session did not close within {CLOSE_TIMEOUT_S} s; exiting anyway",
                  file=sys.stderr)
    # Everything is closed (the recorder's file too): skip the interpreter's final teardown, whose
    # garbage collection of the scientific imports alone took 3-4 s on a loaded 2-core host and
    # outlived the runner's stop timeout.
    service._exited.set()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)
