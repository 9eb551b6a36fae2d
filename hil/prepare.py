"""Compile ahead: every numba kernel and the MAVLink dialect built and cached before anything waits on them.

numba compiles a kernel on its first call and caches it (NUMBA_CACHE_DIR); on a cold cache that is
~20-40 s of CPU on a 2-core machine, more on a busy one. `python -m hil.prepare` (run by `./dev` before
every command, a few seconds when the cache is warm) builds them once, one after another, so no
readiness wait of a session depends on compile time.

A service that still has work to do before it is ready (a cache made stale by an edit, a host without
`./dev`) says so with `preparing(...)`: a heartbeat line on stderr every HEARTBEAT_S while its process
uses CPU. The session runner reads it (`heartbeat_of`) and keeps waiting; a service that is neither
ready nor making progress is a stall, and the runner names it with what it was doing.
"""
from __future__ import annotations

import argparse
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


SLOW_S = 2.0  # a step that took longer compiled something: said even with --quiet


def prepare(scenario: str = "paper-c", say=print) -> dict[str, float]:
    """Build every cached artefact once; returns the seconds each took."""
    from hil.mavlink import dialect
    from hil.scenario import load_scenario
    from hil.setup import build
    from hil.sim import warm_plant
    from hil.sim_session import simulate

    took: dict[str, float] = {}

    def timed(name: str, work) -> None:
        start = time.perf_counter()
        with preparing("setup", f"compiling {name}", out=sys.stdout, every_s=5.0):  # only a cold cache lasts 5 s
            work()
        took[name] = time.perf_counter() - start
        (say if took[name] < SLOW_S else print)(f"prepared {name} in {took[name]:.1f} s")

    loaded = load_scenario(scenario, ["duration_s=0.05"])
    timed("the plant's kernels", lambda: warm_plant(build(loaded)))  # the services' plant, the rig emulator's
    timed("the compiled sim loop", lambda: simulate(loaded, None))  # hil sim
    timed("the MAVLink dialect", dialect.module)
    return took


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="hil prepare", description=__doc__.split("\n\n")[0])
    ap.add_argument("--quiet", action="store_true", help="say only what compiled (a step of over 2 s) or failed")
    args = ap.parse_args(argv)
    say = (lambda _line: None) if args.quiet else print
    try:
        took = prepare(say=say)
    except Exception as exc:  # one line naming what failed, never a traceback
        print(f"hil prepare: FAILED: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    say(f"prepared in {sum(took.values()):.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
