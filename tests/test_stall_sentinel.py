"""The benchmarks' host-stall sentinel: a watcher that fails is reported as unwatched, never as a CPU
without stalls (which would clear the misses under it)."""
from __future__ import annotations

import subprocess
import sys

from benchmarks.stall_sentinel import Sentinel, overlapping


def _child(code: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_a_failed_watcher_is_reported_and_a_working_ones_stalls_are_kept():
    report = '{"cpu": 0, "wakeups": 10, "stalls": [[1000, 500]]}'
    watching = _child(f"import signal, sys; signal.signal(signal.SIGTERM, lambda *_: (print({report!r}), sys.exit(0)));"
                      " print('ready', flush=True); signal.pause()")
    assert watching.stdout.readline() == "ready\n"  # its SIGTERM handler is in place
    failing = _child("import sys; print('cannot set SCHED_FIFO', file=sys.stderr); sys.exit(3)")
    failing.wait(30)  # it failed before the session ended, as a watcher refused its priority does
    sentinel = Sentinel(procs=[(0, watching), (1, failing)])
    got = sentinel.stop()
    assert got[0] == {"cpu": 0, "wakeups": 10, "stalls": [[1000, 500]]}
    assert got[1]["cpu"] == 1 and "exit 3" in got[1]["failed"] and "SCHED_FIFO" in got[1]["failed"]
    assert overlapping(got, 1200, 1300) == [(0, 500 / 1e6)]  # the failed CPU adds nothing, and breaks nothing
