"""Compile ahead: heartbeats while a service prepares, and a readiness wait that fails only on a stall."""
from __future__ import annotations

import io
import queue
import threading

import pytest

from hil.session.heartbeat import heartbeat_of, preparing
from hil.session.processes import SessionFailed
from hil.session.run import PREPARE_LIMIT_S, wait_until_ready


class _Lines(io.StringIO):
    """A stream that says when a line arrived."""

    def __init__(self):
        super().__init__()
        self.arrived = threading.Event()

    def write(self, text):
        self.arrived.set()
        return super().write(text)


def test_a_busy_preparation_beats_and_the_line_parses_back():
    out = _Lines()
    with preparing("plant", "compiling the plant's kernels", out=out, every_s=0.02):
        spins = 0
        while not out.arrived.wait(0) and spins < 50_000_000:  # CPU, not a sleep: a blocked wait would not beat
            spins += 1
    line = out.getvalue().splitlines()[0]
    assert heartbeat_of(line) == ("plant", line.split(": ", 1)[1])
    assert line.startswith("preparing plant: compiling the plant's kernels, ")
    assert heartbeat_of("plant: something else") is None
    assert heartbeat_of("ready plant") is None


def test_a_blocked_preparation_does_not_beat():
    out = _Lines()
    never = threading.Event()
    with preparing("plant", "waiting", out=out, every_s=0.01):
        never.wait(0.1)  # the body blocks: no CPU, so no sign of progress
    assert out.getvalue() == ""


class _Clock:
    """The readiness wait's monotonic clock, moved by the test."""

    def __init__(self):
        self.now = 1000.0

    def __call__(self):
        return self.now


class _Inbox:
    """The runner's inbox, replayed from a script of (seconds later, message); time jumps as items are taken."""

    def __init__(self, clock, script):
        self.clock, self.script = clock, list(script)

    def get(self, timeout):
        if not self.script:
            self.clock.now += timeout
            raise queue.Empty
        dt, item = self.script.pop(0)
        self.clock.now += dt
        return item


def _wait(script, timeout_s=30.0):
    clock = _Clock()
    ready, events, failures, said = set(), [], [], []
    wait_until_ready(_Inbox(clock, script), {"plant", "controller"}, ready, events, failures, lambda: None,
                     timeout_s=timeout_s, say=said.append, clock=clock)
    return ready, said


def test_heartbeats_keep_a_compiling_service_waited_for_past_the_stall_timeout():
    beats = [(10.0, ("preparing", ("plant", "compiling the plant's kernels, %d s" % (10 * i)))) for i in range(1, 10)]
    ready, said = _wait([(1.0, ("ready", "controller")), *beats, (10.0, ("ready", "plant"))])
    assert ready == {"plant", "controller"}  # 100 s in all, never 30 s without a sign of progress
    assert said and said[0].startswith("plant: compiling the plant's kernels")


def test_a_service_without_progress_is_named_as_stalled_with_what_it_was_doing():
    script = [(1.0, ("ready", "controller")), (5.0, ("preparing", ("plant", "compiling the plant's kernels, 5 s")))]
    with pytest.raises(SessionFailed, match=r"not ready within 30 s without progress: plant "
                                            r"\(last seen compiling the plant's kernels, 5 s\)"):
        _wait(script)


def test_no_service_may_prepare_for_ever():
    beats = [(20.0, ("preparing", ("plant", "compiling"))) for _ in range(int(PREPARE_LIMIT_S / 20) + 2)]
    with pytest.raises(SessionFailed, match=f"not ready within {PREPARE_LIMIT_S:g} s: plant"):
        _wait([(1.0, ("ready", "controller")), *beats])
