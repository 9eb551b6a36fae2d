"""In-process speed of `hil sim`: real-time factor of paper-c and the controller step.

    ./dev bench            (all benchmarks)    python -m benchmarks.sim_speed --runs 5

Figures, each the median of --runs runs in this process, the cases' runs interleaved (numba's compiles cached
and loaded first):
recording at the default rates (MCAP written by a child process) and metrics only (no MCAP, for sweeps),
both played by the compiled loop (hil.sim.compiled), then both through the Python loop (hil.sim.loop.run: what a
session the compiled loop cannot play gets). Each with its wall time split: the compiled loop's into the
precompute (platform states, references, noise), the compiled loop (whose plant kernel share is measured
apart: the same periods' RK4 alone) and the recording; the Python loop's into plant, controller, sensors,
recording/collection and the rest (platform states, truth). Then the controller step, Python and compiled.
"""
from __future__ import annotations

import argparse
import math
import os
import statistics
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np
from numba import njit

import crane_controller as cc
from crane_controller import controller
from hil.plant import dynamics as dyn
from hil.plant import model as plant_model
from hil.scenario.build import build
from hil.scenario.schema import load_scenario
from hil.sim import compiled as sim_compiled
from hil.sim import compiled_controller
from hil.sim.session import simulate


def rtf_runs(scenario: str, cases: tuple, runs: int) -> list[dict]:
    """Each case's runs, interleaved (case after case, run after run) so a busy spell of the machine's other
    work weighs on every case alike; per case its median and the timings of the median run."""
    loaded = load_scenario(scenario)
    factors: list[list[float]] = [[] for _ in cases]
    timings: list[list] = [[] for _ in cases]
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(runs):
            for c, (_label, record, compiled, _target) in enumerate(cases):
                out = Path(tmp) / f"{i}.mcap" if record else None
                tm = simulate(loaded, out, compiled=compiled).result.timings
                factors[c].append(tm.real_time_factor())
                timings[c].append(tm)
    return [{"rtf_median": statistics.median(f), "rtf_runs": f, "timings": t[f.index(statistics.median_low(f))],
             "simulated_s": loaded.scenario.duration_s} for f, t in zip(factors, timings)]


@njit  # not cached: numba's cache would not see a change in the kernel it compiles in (hil.sim.compiled)
def _plant_periods(x, u, base, params, dt_s, substeps, n):
    for k in range(n):
        dyn.advance_moving(x, u, True, base[k], base[k + 1], params, dt_s, substeps)


def plant_kernel_s(scenario: str, repeat: int = 3) -> float:
    """The RK4 kernel alone over a session's periods (its deck motion, the valves shut to hold the crane)."""
    setup = build(load_scenario(scenario))
    n = int(round(setup.scenario.duration_s / setup.control_dt_s))
    open_loop = sim_compiled.OpenLoop(setup)
    open_loop.chunk(0, n)
    base = open_loop.base
    x0 = plant_model.initial_state(setup.plant_packed, setup.initial_q).x
    best = float("inf")
    for _ in range(repeat + 1):  # the first loads the compiled kernel
        x = x0.copy()
        t0 = time.perf_counter()
        _plant_periods(x, np.zeros(3), base, setup.plant_packed, setup.plant_dt_s, setup.rig.timing.substeps, n)
        best = min(best, time.perf_counter() - t0)
    return best


def _controller_case():
    setup = build(load_scenario("paper-c"))
    design = cc.design(setup.controller)
    state = cc.set_move(cc.initial_state(setup.move.start_m), setup.move)
    q = setup.initial_q
    inputs = cc.ControllerInputs(0.0, 0, (q[0], q[1]), q[2], 0.01, (0.1, 9.8), (8.1e6, 7.5e6, 8.2e6), 0.0, 0.0, 0.0)
    state, _ = cc.step(design, state, inputs)
    return design, state, inputs


def controller_step_us(repeat: int = 7, number: int = 5000) -> float:
    design, state, inputs = _controller_case()
    times = timeit.repeat(lambda: cc.step(design, state, inputs), number=number, repeat=repeat)
    return statistics.median(times) / number * 1e6


@njit  # not cached, as _plant_periods
def _compiled_steps(design, state, inputs, ref, lean, n):
    state, out = controller.step_on(design, state, inputs, ref, lean)
    for _ in range(n - 1):  # the state carried, as in a session (nothing to hoist out of the loop)
        state, out = controller.step_on(design, state, inputs, ref, lean)
    return out


def compiled_controller_step_us(n: int = 200_000) -> float:
    design, state, inputs = _controller_case()
    args = (compiled_controller.mirror(design), compiled_controller.compiled_state(state), inputs,
            state.move.at(0.0), state.move.lean(0.0))
    _compiled_steps(*args, 1)
    t0 = time.perf_counter()
    _compiled_steps(*args, n)
    return (time.perf_counter() - t0) / n * 1e6


def prediction_step_us(repeat: int = 5, periods: int = 2000) -> tuple[float, float]:
    """The deck predictor's step (crane_controller.prediction, six signals, the scenario defaults) per control
    period: the median over the periods (most update no fit) and the worst period's median (two fits update)."""
    from crane_controller import prediction

    d = prediction.design((0.005, 0.005, 0.005), 5, 6, 20.0, 2.0, 0.005)
    state = prediction.initial_state(d)
    decks = [tuple(0.02 * math.sin(0.0125 * k + i) for i in range(6)) for k in range(periods + 1000)]
    for deck in decks[:1000]:  # fitted: every signal predicts
        state, _ = prediction.step(d, state, deck)
    per_period = [[] for _ in range(periods)]
    for _ in range(repeat):
        st = state
        for k, deck in enumerate(decks[1000:]):
            t0 = time.perf_counter()
            st, _ = prediction.step(d, st, deck)
            per_period[k].append(time.perf_counter() - t0)
    medians = [statistics.median(ts) for ts in per_period]
    by_phase = [statistics.median(medians[i::5]) for i in range(5)]  # the fits update in turn, every 5th period
    return statistics.median(medians) * 1e6, max(by_phase) * 1e6


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--scenario", default="paper-c")
    args = parser.parse_args(argv)
    warm = load_scenario(args.scenario, ["duration_s=0.1"])
    simulate(warm, None)  # load the compiled loop (numba's cache) and the plant once
    simulate(warm, None, compiled=False)
    load = os.getloadavg()[0]
    print(f"sim speed, {args.scenario}, median of {args.runs} runs, {os.cpu_count()} cores, load average {load:.2f}")
    cases = (("recording (default rates)", True, True, 50), ("metrics only", False, True, 200),
             ("recording, Python loop", True, False, None), ("metrics only, Python loop", False, False, None))
    for (label, record, compiled, target), r in zip(cases, rtf_runs(args.scenario, cases, args.runs)):
        tm = r["timings"]
        goal = f"target >= {target}x" if target else "what a session the compiled loop cannot play gets"
        print(f"  {label:<27} {r['rtf_median']:6.1f}x real time ({goal}); "
              f"runs {', '.join(f'{x:.1f}' for x in r['rtf_runs'])}")
        head = f"  {'':<27} split of {tm.wall_s:.3f} s wall for {r['simulated_s']:.0f} s:"
        if tm.compiled_loop_s > 0.0:
            plant = plant_kernel_s(args.scenario)
            rec = f"recording {tm.recording_s:.3f} (periods as objects, encoded, to the writer process), " if record else ""
            print(f"{head} precompute {tm.precompute_s:.3f} (platform states, references, noise), compiled loop "
                  f"{tm.compiled_loop_s:.3f} (sensors, controller, truth, plant; the plant kernel alone takes "
                  f"{plant:.3f}), {rec}rest {tm.wall_s - tm.precompute_s - tm.compiled_loop_s - tm.recording_s:.3f}")
        else:
            rest = tm.wall_s - tm.plant_s - tm.controller_s - tm.sensors_s - tm.recording_s
            print(f"{head} plant {tm.plant_s:.3f}, controller {tm.controller_s:.3f}, sensors {tm.sensors_s:.3f}, "
                  f"{'recording' if record else 'collection'} {tm.recording_s:.3f}, loop rest (platform states, "
                  f"truth) {rest:.3f}")
    print(f"  controller step             {controller_step_us():6.1f} us median (target <= 20 us); compiled "
          f"{compiled_controller_step_us():.2f} us")
    typical_us, worst_us = prediction_step_us()
    print(f"  deck predictor step         {typical_us:6.1f} us median per period, {worst_us:.1f} us on a period whose "
          "fits update (six signals, Python)")
    print(f"  load average at the end {os.getloadavg()[0]:.2f} (2 cores shared: other work moves these figures)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
