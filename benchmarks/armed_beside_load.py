"""Do real-time sessions stay armed beside other work? Consecutive sessions per backend, idle and loaded.

    python -m benchmarks.armed_beside_load [--sessions 10] [--duration-s 40] [--backends sim mavlink]
                                           [--load busy|lockstep] [--conditions idle loaded]

Each session is `hil run paper-c --mode real-time` with --rt-priority (the real-time defaults: plant and
controller peer to peer, SCHED_FIFO, pinned), on the simulated backend or through MAVLink against the rig
emulator. "loaded" runs other work at normal priority for the whole condition: two busy processes (a
Python loop each, one per core), or a lockstep session after another (`--load lockstep`). Every session
is judged as `hil run` judges it (ended ARMED, missed deadlines) and its efficiency compared with `hil
sim` of the same scenario (target: every session ARMED to the end, within 0.5 percentage point).
Prints a table; asserts nothing.
"""
from __future__ import annotations

import argparse
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from benchmarks.proc import RT_WAIT_S
from benchmarks.zenoh_floor import cores
from hil.scenario.schema import load_scenario
from hil.session.run import run_session
from hil.sim.session import simulate

SCENARIO = "paper-c"
TARGET_PP = 0.5  # efficiency within this many percentage points of hil sim


def start_load(kind: str, tmp: Path) -> list[subprocess.Popen]:
    """Other work at normal priority until stopped: busy loops, or lockstep sessions back to back."""
    if kind == "busy":
        return [subprocess.Popen([sys.executable, "-c", "while True: pass"], start_new_session=True)
                for _ in range(max(2, os.cpu_count() or 2))]
    script = ("import sys\nfrom hil.session.run import run_session\nwhile True:\n"
              f"    run_session({SCENARIO!r}, ['duration_s=30'], mode='lockstep', out=sys.argv[1], verbose=False)\n")
    return [subprocess.Popen([sys.executable, "-c", script, str(tmp / "load-lockstep.mcap")],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)]


def stop_load(procs: list[subprocess.Popen]) -> None:
    for p in procs:  # each leads its own process group: a lockstep load's services go with it
        try:
            os.killpg(p.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
    for p in procs:
        try:
            p.wait(20)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def one_session(backend: str, duration_s: float, out: Path, keep: Path) -> dict:
    o = run_session(SCENARIO, [f"duration_s={duration_s}"], mode="real-time", out=out, verbose=False,
                    rt_priority=True, backend=backend, rt_wait_s=RT_WAIT_S)
    v = o.verdict
    if out.exists() and not (v and v.summary.startswith("ended ARMED")):  # the evidence of a session that failed
        keep.mkdir(parents=True, exist_ok=True)
        shutil.copy(out, keep / out.name)
    return {"ok": o.ok, "armed_end": bool(v and v.summary.startswith("ended ARMED")),
            "armed_fraction": v.armed_fraction if v else 0.0, "missed": (v.missed_fraction or 0.0) if v else None,
            "C": (o.metrics or {}).get("C_efficiency"), "summary": v.summary if v else "; ".join(o.failures)[:160]}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sessions", type=int, default=10, help="consecutive sessions per backend and condition")
    p.add_argument("--duration-s", type=float, default=40.0)
    p.add_argument("--backends", nargs="+", choices=("sim", "mavlink"), default=["sim", "mavlink"])
    p.add_argument("--load", choices=("busy", "lockstep"), default="busy")
    p.add_argument("--conditions", nargs="+", choices=("idle", "loaded"), default=["idle", "loaded"])
    p.add_argument("--keep", type=Path, default=Path("out/armed_beside_load"),
                   help="where the recordings of sessions that did not end ARMED are kept")
    args = p.parse_args(argv)
    info = cores()
    reference = simulate(load_scenario(SCENARIO, [f"duration_s={args.duration_s}"]), None).metrics.get("C_efficiency", float("nan"))
    print(f"armed beside load: {SCENARIO}, {args.sessions} x {args.duration_s:g} s per backend and condition, "
          f"load {args.load!r}, {info['usable_cores']} usable cores; hil sim C_efficiency {reference:.5f}", flush=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        for condition in args.conditions:
            load = start_load(args.load, tmp) if condition == "loaded" else []
            try:
                for backend in args.backends:
                    results = []
                    for i in range(args.sessions):
                        r = one_session(backend, args.duration_s, tmp / f"{condition}-{backend}-{i}.mcap", args.keep)
                        results.append(r)
                        dc = "-" if r["C"] is None else f"{100 * (r['C'] - reference):+.3f} pp"
                        print(f"  {condition:6} {backend:7} #{i + 1:2}: {r['summary']} | C {dc}", flush=True)
                    rows.append((condition, backend, results))
            finally:
                stop_load(load)
    print(f"\n| condition | backend | ended ARMED | within {TARGET_PP} pp of hil sim | armed (median) | "
          "missed deadlines (median / worst) | C - hil sim (worst) |")
    print("|---|---|---|---|---|---|---|")
    for condition, backend, results in rows:
        armed = sum(r["armed_end"] for r in results)
        deltas = [100 * (r["C"] - reference) for r in results if r["C"] is not None]
        close = sum(abs(d) <= TARGET_PP for d in deltas)
        missed = [r["missed"] for r in results if r["missed"] is not None]
        worst = min(deltas, key=lambda d: -abs(d)) if deltas else float("nan")
        print(f"| {condition} ({args.load}) | {backend} | {armed}/{len(results)} | {close}/{len(results)} | "
              f"{100 * statistics.median(r['armed_fraction'] for r in results):.1f} % | "
              f"{100 * statistics.median(missed):.3f} % / {100 * max(missed):.3f} % | {worst:+.3f} pp |"
              if missed else f"| {condition} | {backend} | {armed}/{len(results)} | - | - | - | - |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
