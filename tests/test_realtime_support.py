"""Shared pieces of the real-time, operator and fault tests (no tests here).

A `Session` is `python -m hil.cli.main run ... --mode real-time` on an explicit free loopback port,
its stdout lines in a queue; tests wait on lines, events or recorded seq, with timeouts.
"""
from __future__ import annotations

import fcntl
import queue
import signal
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import psutil
import pytest
import zenoh
from hil_process import ROOT, HilProcess, hil_in_process  # noqa: F401  (ROOT: re-exported for the fault tests)

from hil.messages.heave_hil_pb2 import Event
from hil.transport.config import ZenohEndpoints, make_zenoh_config

SESSION = "local"
# Real-time sessions of parallel test workers take turns: two SCHED_FIFO sessions pinned to the same
# two CPUs would steal each other's deadlines (ordinary CPU load cannot: FIFO preempts it).
LOCK_PATH = Path(tempfile.gettempdir()) / "heave-hil-realtime-tests.lock"


def take_turn():
    """This worker's turn for a real-time session: the open lock file (closing it ends the turn)."""
    lock = open(LOCK_PATH, "w")
    fcntl.flock(lock, fcntl.LOCK_EX)
    return lock


class Session(HilProcess):
    """A real-time `hil run` in the background, with helpers to wait on what it prints."""

    def __init__(self, port: int, out: Path, *extra: str, scenario: str = "paper-c", duration_s: float = 6.0,
                 rt_priority: bool = True):
        self.endpoint = f"tcp/127.0.0.1:{port}"
        self.out = out
        self._lock = take_turn()
        argv = ["run", scenario, "--mode", "real-time", "--out", str(out),
                "--listen", self.endpoint, "--set", f"duration_s={duration_s}", *extra]
        argv.append("--rt-priority" if rt_priority else "--no-rt-priority")
        # The tests judge a SAFE themselves (a stall of the host explains some, then they skip) and measure
        # deadlines in benchmarks: the runner's verdict on either is tested on its own (test_verdict.py).
        argv += ["--set", "session.fail_on_unplanned_safe=false", "--set", "session.max_missed_fraction=1.0"]
        super().__init__(*argv)

    def open_events(self) -> "Events":
        """Events of the session, subscribed once the router is up (before the services start)."""
        self.wait_line(r"^session ", 30)
        return Events(self.endpoint)

    def pid_of(self, service: str) -> int:
        return self.pids[service]

    def wait_running(self, until_t_s: float = 0.5, timeout_s: float = 30.0) -> None:
        """Until the services are up and the plant reports session time >= until_t_s."""
        self.pids: dict[str, int] = {}
        while len(self.pids) < 4:
            m = self.wait_line(r"started (\w+) pid=(\d+)", timeout_s)
            self.pids[m.group(1)] = int(m.group(2))
        self.wait_line(r"running \d+ ticks", timeout_s)
        while float(self.wait_line(r"progress t=([0-9.]+)", timeout_s).group(1)) < until_t_s:
            pass

    def finish(self, timeout_s: float = 40.0) -> int:
        try:
            return super().finish(timeout_s)
        finally:
            self.release()

    def release(self) -> None:
        """Stop the runner if it still runs: SIGINT, so it stops its services and router; if it does not
        end, SIGKILL to it and to every process it started (each in a session of its own, so no group
        signal reaches them: left running, they would load the host for the tests after this one)."""
        if not self._lock.closed:
            if self.process.poll() is None:
                self.process.send_signal(signal.SIGINT)
                try:
                    self.process.wait(15)
                except subprocess.TimeoutExpired:
                    try:
                        started = psutil.Process(self.process.pid).children(recursive=True)
                    except psutil.NoSuchProcess:
                        started = []
                    self.process.kill()
                    self.process.wait()
                    for child in started:
                        try:
                            child.kill()
                        except psutil.NoSuchProcess:
                            pass
            self._lock.close()

    def hil(self, *args: str) -> subprocess.CompletedProcess:
        """An operator command against this session (in this process: no start-up delay)."""
        return hil_in_process(*args, "--connect", self.endpoint, "--session", SESSION)


class Events:
    """The session's events as they happen, from a client of the session's router."""

    def __init__(self, endpoint: str, session: str = SESSION):
        self.session = zenoh.open(make_zenoh_config(ZenohEndpoints(mode="client", connect=(endpoint,))))
        self.queue: queue.SimpleQueue = queue.SimpleQueue()
        self.seen: list[Event] = []
        self._sub = self.session.declare_subscriber(f"hil/{session}/events",
                                                    lambda s: self.queue.put(Event.FromString(s.payload.to_bytes())))

    def wait(self, source: str, kind: str, timeout_s: float = 10.0) -> Event:
        deadline = time.monotonic() + timeout_s
        for ev in self.seen:
            if ev.source == source and ev.kind == kind:
                self.seen.remove(ev)
                return ev
        while True:
            try:
                ev = self.queue.get(timeout=max(0.01, deadline - time.monotonic()))
            except queue.Empty:
                raise AssertionError(f"no event {source}/{kind} within {timeout_s} s; saw "
                                     f"{[(e.source, e.kind, e.detail) for e in self.seen]}")
            if ev.source == source and ev.kind == kind:
                return ev
            self.seen.append(ev)

    def close(self) -> None:
        del self._sub
        self.session.close()


def segments(values: list[str]) -> list[tuple[str, int, int]]:
    """Runs of equal values: (value, first index, last index)."""
    out: list[tuple[str, int, int]] = []
    for i, v in enumerate(values):
        if out and out[-1][0] == v:
            out[-1] = (v, out[-1][1], i)
        else:
            out.append((v, i, i))
    return out


def not_armed_is_still(states) -> None:
    """Wherever the adapter is not ARMED: no valve command applied and the load-holding valves closed."""
    arm = np.asarray(list(states["arm_state"]))
    idle = arm != "ARMED"
    assert np.all(np.asarray(states["u_applied"])[idle] == 0.0)
    assert not np.any(np.asarray(states["load_holding_open"])[idle])


def commands_delayed(rec, t0_s: float, t1_s: float, limit_s: float = 0.005, session: str = SESSION) -> bool:
    """True if a command of session time (t0, t1] took more than limit_s from its publication to the
    recorder: the transport (router, receiving threads) was stalled then, on the path the plant shares."""
    commands = rec.stream(f"hil/{session}/controller/command")
    t = np.asarray(commands["header.t"])
    transit_s = (np.asarray(commands["log_time_ns"]) - np.asarray(commands["publish_time_ns"])) / 1e9
    return bool(np.any(transit_s[(t > t0_s) & (t <= t1_s)] > limit_s))


def unexplained_safe(rec, session: str = SESSION) -> list[str]:
    """SAFE entries not explained by a stall of the machine itself.

    On a shared 2-core host the whole machine sometimes stalls for tens of ms (both the plant's
    loop and the controller wake late); the deadman then rightly goes SAFE. Such an entry is
    'explained' when, within 50 ms before it, the plant's own loop woke more than one period late or
    a command took more than a period to reach the recorder (a stalled transport: seen in CI, 6 ms).
    """
    timing = rec.stream(f"hil/{session}/plant/timing")
    t = np.asarray(timing["header.t"])
    late = np.asarray(timing["wake_late_s"])
    out = []
    for e in rec.stream(f"hil/{session}/events"):
        if e.source == "plant" and e.kind == "safe_entered" and e.detail.startswith("stale_command"):
            window = (t > e.header.t - 0.05) & (t <= e.header.t)
            if not np.any(late[window] > 0.005) and not commands_delayed(rec, e.header.t - 0.05, e.header.t, session=session):
                out.append(e.detail)
    return out


@pytest.fixture
def sessions():
    """`sessions(port, out, *extra, **kw)` starts a Session; teardown kills it and frees the turn lock."""
    started: list[Session] = []

    def start(*args, **kwargs) -> Session:
        s = Session(*args, **kwargs)
        started.append(s)
        return s

    yield start
    for s in started:
        s.release()
