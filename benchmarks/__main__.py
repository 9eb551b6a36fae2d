"""`./dev bench`: every benchmark, printing its numbers (medians; these machines are noisy).

`./dev bench NAME [ARGS...]` runs one benchmark, as `python -m benchmarks.NAME ARGS` (e.g. `./dev bench dora_lockstep`).
"""
from __future__ import annotations

import importlib.util
import subprocess
import sys

from benchmarks import dora_lockstep, reader_speed, session_start, sim_speed, sweep_speed, zenoh_floor


def main(argv: list[str]) -> int:
    if argv:  # one benchmark, as `python -m benchmarks.NAME ARGS`
        name, args = argv[0], argv[1:]
        if name.startswith("_") or importlib.util.find_spec(f"benchmarks.{name}") is None:
            print(f"benchmarks: no benchmark named {name!r}", file=sys.stderr)
            return 2
        return subprocess.run([sys.executable, "-m", f"benchmarks.{name}", *args]).returncode
    sim_speed.main([])
    print()
    subprocess.run([sys.executable, "-m", "benchmarks.recorder_throughput", "--runs", "5"], check=True)
    print()
    zenoh_floor.main(["--runs", "3"])
    print()
    reader_speed.main(["--runs", "5"])
    print()
    sweep_speed.main(["--runs", "3"])
    print()
    session_start.main(["--runs", "5"])
    print()
    dora_lockstep.main(["--runs", "3", "--duration-s", "20"])  # makes dora's own venv first (once, from PyPI)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
