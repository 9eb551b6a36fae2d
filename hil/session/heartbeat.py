"""Heartbeats of progress: a process that is still preparing (compiling kernels, building a long session's
setup) says so on stderr while it uses CPU, so that whoever waits for it can tell work from a stall.

`preparing(service, what)` beats a line per HEARTBEAT_S in which the process used CPU; `heartbeat_of`
reads one back (hil.session.processes: the runner's readiness wait keeps waiting while they come).
"""
from __future__ import annotations

import contextlib
import sys
import threading
import time

HEARTBEAT_S = 2.0
PREFIX = "preparing "  # "preparing <service>: <what>, <elapsed> s"
MIN_CPU_FRACTION = 0.05  # of a heartbeat period, in CPU, to count as progress (a blocked wait uses none)


@contextlib.contextmanager
def preparing(service: str, what: str, out=None, every_s: float = HEARTBEAT_S):
    """While the body runs: a heartbeat line per `every_s` in which this process used CPU."""
    out = out or sys.stderr
    done = threading.Event()
    start = time.monotonic()

    def beat() -> None:
        cpu = time.process_time()
        while not done.wait(every_s):
            now_cpu = time.process_time()
            if now_cpu - cpu >= MIN_CPU_FRACTION * every_s:
                out.write(f"{PREFIX}{service}: {what}, {time.monotonic() - start:.0f} s\n")
                out.flush()
            cpu = now_cpu

    thread = threading.Thread(target=beat, name=f"preparing {service}", daemon=True)
    thread.start()
    try:
        yield
    finally:
        done.set()
        thread.join()


def heartbeat_of(line: str) -> tuple[str, str] | None:
    """(service, what it is doing) from a heartbeat line; None for any other line."""
    if not line.startswith(PREFIX) or ": " not in line:
        return None
    service, what = line[len(PREFIX):].split(": ", 1)
    return service, what.strip()
