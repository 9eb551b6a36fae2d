"""Speed of `hil sweep`: cells per second in process, on the local pool and on Dask, and what a cell costs.

    ./dev bench            (all benchmarks)    python -m benchmarks.sweep_speed --runs 3 --cells 24

One sweep of paper-c (--cells cells: heave amplitude x gain, --duration-s sessions, metrics only) per engine
and run, each from nothing (a fresh results directory; the pool forks its workers, a `--cluster local`
sweep starts its LocalCluster), then again on an already running LocalCluster (its workers warm: what a
long sweep on a cluster sees). Printed, as medians over --runs: wall time and cells/s of each, the
per-cell overhead (serial wall per cell against one in-process `simulate` of the same session), and the
scaling efficiency on the machine's cores (rate / (serial rate x workers)) and the share of the wall time the
workers spent running cells (the rest: start-up, the check, hand-offs; on a host shared with other work the
efficiency also shows how much of the cores the others took). The check before the runs is
part of every sweep's time: each cell is built twice (checked, then run).
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from hil.scenario.schema import load_scenario
from hil.sim.session import simulate
from hil.sweep.engines import cores
from hil.sweep.run import run_sweep
from hil.sweep.spec import from_command_line


def sweep_spec(cells: int, duration_s: float):
    gains = 2
    amplitudes = max(1, cells // gains)
    values = ",".join(f"{0.05 + 0.1 * i / max(1, amplitudes - 1):.4f}" for i in range(amplitudes))  # 0.05-0.15 m
    return from_command_line("paper-c", [f"platform.amplitude_m={values}", "controller.kp_per_s=6,8"], None,
                             [f"duration_s={duration_s}"])


def one_run_s(duration_s: float, runs: int) -> float:
    loaded = load_scenario("paper-c", [f"duration_s={duration_s}", "platform.amplitude_m=0.1"])
    simulate(loaded, None)  # kernels loaded
    times = []
    for _ in range(max(3, runs)):
        t = time.perf_counter()
        simulate(loaded, None)
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def timed_sweep(spec, root: Path, name: str, **engine) -> tuple[float, int, list[float]]:
    """Wall time, cells run, and each cell's own run time in its worker (its wall_s)."""
    out = Path(tempfile.mkdtemp(prefix=name, dir=root))
    t = time.perf_counter()
    outcome = run_sweep(spec, out, progress=False, **engine)
    return time.perf_counter() - t, outcome.ran, [r["wall_s"] for r in outcome.rows if "wall_s" in r]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1)
    ap.add_argument("--cells", type=int, default=24)
    ap.add_argument("--duration-s", type=float, default=20.0)
    args = ap.parse_args(argv)
    from distributed import LocalCluster

    spec = sweep_spec(args.cells, args.duration_s)
    n_cores = cores()
    single = one_run_s(args.duration_s, args.runs)
    walls: dict[str, list[float]] = {}
    busy: dict[str, list[float]] = {}
    serial_cells: list[float] = []
    ran = 0
    with tempfile.TemporaryDirectory() as tmp, LocalCluster(n_workers=n_cores, threads_per_worker=1, processes=True,
                                                            host="127.0.0.1", dashboard_address="127.0.0.1:0") as lc:
        root = Path(tmp)
        timed_sweep(spec, root, "warm", cluster=lc.scheduler_address)  # the running cluster's workers load kernels
        for _ in range(args.runs):  # interleaved: a busy spell of the machine weighs on every engine alike
            for name, engine in (("serial", {"workers": 1}), ("pool", {"workers": n_cores}),
                                 ("dask local (started per sweep)", {"cluster": "local", "workers": n_cores}),
                                 ("dask, running LocalCluster", {"cluster": lc.scheduler_address})):
                wall, ran, cell_s = timed_sweep(spec, root, name.split()[0], **engine)
                walls.setdefault(name, []).append(wall)
                busy.setdefault(name, []).append(sum(cell_s) / (wall * (1 if name == "serial" else n_cores)))
                if name == "serial":
                    serial_cells += cell_s
    serial_rate = ran / statistics.median(walls["serial"])
    print(f"sweep_speed: paper-c, {ran} cells of {args.duration_s:g} s sessions, {n_cores} cores, median of {args.runs} run(s)")
    print(f"  one in-process run (simulate, metrics only): {single * 1e3:.0f} ms")
    for name, w in walls.items():
        wall = statistics.median(w)
        rate = ran / wall
        workers = 1 if name == "serial" else n_cores
        eff = "" if name == "serial" else f", scaling efficiency {100 * rate / (serial_rate * workers):.0f} % of ideal"
        print(f"  {name:<32} {wall:6.2f} s  {rate:5.2f} cells/s{eff}; workers running cells "
              f"{100 * statistics.median(busy[name]):.0f} % of the wall time")
    per_cell, run_s = statistics.median(walls["serial"]) / ran, statistics.median(serial_cells)
    print(f"  per-cell overhead in process: {1e3 * (per_cell - run_s):.0f} ms on top of the cell's run "
          f"({run_s * 1e3:.0f} ms, median in the serial sweeps): {per_cell / run_s:.2f}x one run "
          "(the check builds each cell once more)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
