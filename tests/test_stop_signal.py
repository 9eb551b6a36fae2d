"""A service hears its stop signal even while its main thread is stuck in native code, and the runner
reports where a service that outlives its stop is stuck.

The main thread is held in pthread_mutex_lock on a mutex it already holds: a native wait that, unlike a
sleep or a read, is not broken by a signal, so Python's own handler would run only after it (never). That is
what a Zenoh put blocked under congestion control looks like from Python.
"""
from __future__ import annotations

import subprocess
import sys
import textwrap
import threading
import time
from collections import deque
from pathlib import Path

from hil.session import processes
from hil.session.processes import Child, dump_stacks

STUCK_MAIN = textwrap.dedent("""
    import ctypes, os, signal, sys, threading
    from services._shell import hear_stop_signals
    if sys.argv[1] == "heard":
        hear_stop_signals(lambda: (print("stop heard", flush=True), os._exit(0)))
    from hil.session.processes import answer_stack_requests
    answer_stack_requests()  # as every service does
    libc = ctypes.CDLL(None)
    mutex = ctypes.create_string_buffer(64)  # zeroed: a default (non-recursive) pthread mutex
    libc.pthread_mutex_lock(mutex)
    signal.signal(signal.SIGTERM, lambda *_: os._exit(3))  # the Python handler: never reached here
    print("ready", flush=True)
    libc.pthread_mutex_lock(mutex)  # held already: waits for ever, signals or not
""")
WAIT_S = 30.0  # a generous bound for a loaded host; a pass takes well under a second


def _stuck(mode: str) -> subprocess.Popen:
    """The process, once its main thread waits in the kernel (a SIGTERM before that would meet Python code)."""
    p = subprocess.Popen([sys.executable, "-c", STUCK_MAIN, mode], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "ready"
    deadline = time.monotonic() + WAIT_S
    while not _in_futex_wait(p.pid):
        assert time.monotonic() < deadline, "the main thread never waited on its mutex"
        threading.Event().wait(0.01)
    return p


def _in_futex_wait(pid: int) -> bool:
    """The main thread sleeps in the kernel on a futex (its wait channel, else its syscall: 202 on x86-64)."""
    task = Path(f"/proc/{pid}/task/{pid}")
    return "futex" in (task / "wchan").read_text() or (task / "syscall").read_text().split(" ")[0] == "202"


def test_sigterm_is_heard_while_the_main_thread_is_stuck_in_native_code():
    p = _stuck("heard")
    p.terminate()
    try:
        assert p.wait(WAIT_S) == 0
    finally:
        p.kill()
    assert p.stdout.read().strip() == "stop heard"


def test_without_the_listener_the_same_process_does_not_stop_and_its_stacks_show_where():
    p = _stuck("python-handler-only")
    child = Child("plant", p, deque(maxlen=30))
    threading.Thread(target=child.pump, daemon=True).start()
    p.terminate()
    try:
        p.wait(1.0)
        raise AssertionError("the process stopped: the test no longer shows a stuck main thread")
    except subprocess.TimeoutExpired:
        pass
    stacks = dump_stacks(child)
    p.kill()
    p.wait()
    text = "\n".join(stacks)
    assert "most recent call first" in text and "<string>" in text, text


def test_a_process_without_a_stack_handler_is_never_sent_the_signal_that_would_kill_it():
    p = subprocess.Popen([sys.executable, "-c", "import sys; print('ready', flush=True); sys.stdin.read()"],
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "ready"
        assert not processes.catches(p.pid, processes.STACKS_SIGNAL)
        assert dump_stacks(Child("rig-emulator", p, deque(maxlen=30))) == []
        assert p.poll() is None  # SIGUSR1's default action would have ended it
    finally:
        p.kill()
        p.wait()
    stuck = _stuck("python-handler-only")  # faulthandler registered: it catches it
    try:
        assert processes.catches(stuck.pid, processes.STACKS_SIGNAL)
    finally:
        stuck.kill()
        stuck.wait()
