"""`./dev bench`: every benchmark, printing its numbers (medians; these machines are noisy)."""
from __future__ import annotations

import sys

from benchmarks import dora_lockstep, reader_speed, sim_speed, sweep_speed, zenoh_floor


def main() -> int:
    sim_speed.main([])
    print()
    import subprocess

    subprocess.run([sys.executable, "-m", "benchmarks.recorder_throughput", "--runs", "5"], check=True)
    print()
    zenoh_floor.main(["--runs", "3"])
    print()
    reader_speed.main(["--runs", "5"])
    print()
    sweep_speed.main(["--runs", "3"])
    print()
    dora_lockstep.main(["--runs", "3", "--duration-s", "20"])  # makes dora's own venv first (once, from PyPI)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
