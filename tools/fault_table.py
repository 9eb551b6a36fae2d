"""Render docs/faults.md from the fault matrix (tests/fault_matrix.py).

  .venv/bin/python tools/fault_table.py         the table; the measured numbers kept from the page
  ./dev faults (= tools/fault_table.py --run)    run the matrix's own rows first (pytest, 2 workers; the
                                                `hil up` ones too, which ./dev test leaves out) and put
                                                what they measured beside the table
A row failing its test fails the rendering: the page never states what its test did not show.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
import fault_matrix  # the table lives with the tests that show it

PAGE = ROOT / "docs" / "faults.md"
MEASURED_HEAD = "## Measured in the last run"
INTRO = """# The fault matrix

What each fault of each service does, in real time and in lockstep: what the plant does and how soon it is
safe, what the recording keeps, what the operator is told, and whether the session can re-arm. Every row
names the test that shows it; this page is rendered from the same table those tests assert
(`tests/fault_matrix.py`, by `tools/fault_table.py`), and a test fails when the two differ. A row marked
**not yet shown** states a gap, not a behaviour.

Faults: `kill -9` (SIGKILL), `SIGSTOP 2 s` (SIGSTOP, then SIGCONT after 2 s), `restart` (by an agent of
`hil up`, as the manifest's restart policy asks). Each row's fault comes at session time ~1.5 s of a
`hil run paper-c` (real time: 6 s; lockstep: 8 s), or of a one-host `hil up` on loopback (the rows shown by
`test_up_fault`, with an agent and a router of their own). `./dev faults` runs every row and renders this
page with what they measured; `./dev test` leaves out the rows marked `./dev faults` (~4 min of sessions
whose paths are shown in lockstep or by other tests too).

{note}

"""


def measured_from(results: Path) -> dict[str, str]:
    return {json.loads(p.read_text())["row"]: json.loads(p.read_text())["measured"] for p in results.glob("*.json")}


def run_rows() -> dict[str, str]:
    with tempfile.TemporaryDirectory() as results:
        env = {**os.environ, "HIL_FAULT_RESULTS": results}
        r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-n", "2", "-p", "no:cacheprovider",
                            "tests/test_fault_matrix.py"], check=False, cwd=ROOT, env=env)
        if r.returncode != 0:
            raise SystemExit(f"fault_table: the matrix's tests failed (pytest exit {r.returncode}); page not written")
        return measured_from(Path(results))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run", action="store_true", help="run the matrix's rows and add what they measured")
    args = p.parse_args(argv)
    old = PAGE.read_text() if PAGE.exists() else ""
    if args.run:
        measured = f"{MEASURED_HEAD}\n\n{fault_matrix.measured_markdown(run_rows())}"
    else:
        measured = old[old.index(MEASURED_HEAD):] if MEASURED_HEAD in old else ""
    PAGE.write_text(INTRO.format(note=fault_matrix.STOP_NOTE) + fault_matrix.markdown() + "\n" + measured)
    print(f"wrote {PAGE.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
