"""What a session costs before its first tick: `hil run` of a 1 s lockstep paper-c, again and again.

Each run is a real `hil run` (its router, the four services, the recorder's file, the metrics). Printed per
condition, as medians over the runs: the wall time to "all services ready" and to the runner's exit, and the
CPU time of the whole process tree (the runner and everything it waited for). Two conditions alternate in
one sitting, so their ratio is measured on one host state:
  warm   the LQR gains in the cache `hil prepare` fills (hil.scenario.gain_cache): how every session starts;
  fresh  a new, empty gain cache per session: each process that designs the controller imports
         python-control and solves the gains itself, as every session did before the cache.

    .venv/bin/python -m benchmarks.session_start --runs 5
"""
from __future__ import annotations

import argparse
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from hil.scenario.gain_cache import CACHE_ENV

CONDITIONS = ("warm", "fresh")
READY_LINE = re.compile(r"^all services ready")


def one_session(out_dir: Path, gain_cache: str) -> dict[str, float]:
    """One `hil run`; its wall times (s) to readiness and to exit, and the CPU (s) of its process tree."""
    env = {**os.environ, CACHE_ENV: gain_cache}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "hil.cli.main", "run", "paper-c", "--mode", "lockstep",
                             "--set", "duration_s=1", "--out", str(out_dir / "run.mcap")],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    ready_s = float("nan")
    lines = []
    for line in proc.stdout:
        lines.append(line)
        if READY_LINE.match(line):
            ready_s = time.perf_counter() - started
    code = proc.wait()
    wall_s = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if code != 0:
        raise SystemExit(f"session_start: hil run exited {code}: {''.join(lines[-3:]).strip()}")
    # RUSAGE_CHILDREN counts reaped descendants; the runner waits for its router and services before it exits.
    cpu_s = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"ready_s": ready_s, "wall_s": wall_s, "cpu_s": cpu_s}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="benchmarks.session_start", description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="sessions per condition (alternated)")
    args = ap.parse_args(argv)
    if args.runs < 1:
        print("session_start: --runs must be >= 1", file=sys.stderr)
        return 2
    warm_cache = os.environ.get(CACHE_ENV, "")
    if not warm_cache:
        print(f"session_start: {CACHE_ENV} is not set; run it through ./dev bench (which sets it and runs "
              "hil prepare) or set it to a prepared cache", file=sys.stderr)
        return 2
    results: dict[str, list[dict[str, float]]] = {c: [] for c in CONDITIONS}
    with tempfile.TemporaryDirectory(prefix="session-start-") as tmp:
        root = Path(tmp)
        for run in range(args.runs):
            for condition in CONDITIONS:
                cache = warm_cache if condition == "warm" else str(root / f"gains-{run}")
                results[condition].append(one_session(root, cache))
    print(f"session start: `hil run paper-c --mode lockstep --set duration_s=1`, {args.runs} run(s) per condition, "
          "alternated; medians")
    print(f"{'condition':10s} {'ready s':>9s} {'wall s':>9s} {'CPU s':>9s}")
    med = {c: {k: statistics.median(r[k] for r in results[c]) for k in ("ready_s", "wall_s", "cpu_s")}
           for c in CONDITIONS}
    for c in CONDITIONS:
        print(f"{c:10s} {med[c]['ready_s']:9.2f} {med[c]['wall_s']:9.2f} {med[c]['cpu_s']:9.2f}")
    print(f"warm / fresh: ready {med['warm']['ready_s'] / med['fresh']['ready_s']:.2f}, "
          f"wall {med['warm']['wall_s'] / med['fresh']['wall_s']:.2f}, CPU {med['warm']['cpu_s'] / med['fresh']['cpu_s']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
