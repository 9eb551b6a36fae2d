"""`hil prepare` (`python -m hil.cli.prepare`, run by `./dev` before every run, test and benchmark): compile ahead.

Also solves the shipped scenarios' LQR gains into this machine's cache (hil.scenario.gain_cache).

numba compiles a kernel on its first call and caches it (NUMBA_CACHE_DIR); on a cold cache that is
~20-40 s of CPU on a 2-core machine, more on a busy one. Built here once, one after another, no
readiness wait of a session depends on compile time (a few seconds when the cache is warm).
"""
from __future__ import annotations

import argparse
import sys
import time

from hil.session.heartbeat import preparing

SLOW_S = 2.0  # a step that took longer compiled something: said even with --quiet


def prepare(scenario: str = "paper-c", say=print) -> dict[str, float]:
    """Build every cached artefact once; returns the seconds each took."""
    from hil.mavlink import dialect
    from hil.scenario.build import build
    from hil.scenario.schema import load_scenario
    from hil.sim.loop import warm_leg_feedback, warm_plant
    from hil.sim.session import simulate

    took: dict[str, float] = {}

    def timed(name: str, work) -> None:
        start = time.perf_counter()
        with preparing("setup", f"compiling {name}", out=sys.stdout, every_s=5.0):  # only a cold cache lasts 5 s
            work()
        took[name] = time.perf_counter() - start
        (say if took[name] < SLOW_S else print)(f"prepared {name} in {took[name]:.1f} s")

    loaded = load_scenario(scenario, ["duration_s=0.05"])
    setup = build(loaded)
    timed("the controller's gains", design_shipped)  # python-control's LQR solutions, into gain_cache
    timed("the plant's kernels", lambda: warm_plant(setup))  # the services' plant, the rig emulator's
    timed("the leg feedback's solver", lambda: warm_leg_feedback(setup))  # a tilting deck's, in the controller
    timed("the compiled sim loop", lambda: simulate(loaded, None))  # hil sim
    timed("the MAVLink dialect", dialect.module)
    return took


def design_shipped() -> None:
    """Every shipped scenario's controller design, so that no service imports python-control to solve one."""
    from crane_controller import design
    from hil.scenario import gain_cache
    from hil.scenario.build import controller_params, rigs
    from hil.scenario.schema import load_scenario, shipped_scenarios

    for name in shipped_scenarios():  # the controller's parameters only: no session built (envelope checks)
        loaded = load_scenario(name)
        design(controller_params(loaded.scenario, rigs(loaded)[0]), lqr_gain=gain_cache.lqr_gain)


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
