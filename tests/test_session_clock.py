"""Real-time session time 0 across hosts: clocks that disagree are refused before t0 is chosen.

The pure rule (hil.transport.clock_sync.clock_problems) and a real `hil run` with the fake-clock hook
(HIL_FAKE_CLOCK_OFFSET_NS, services/_shell.py): the platform generator's clock 50 ms ahead of the
runner's is measured through Zenoh and the session does not start; the other services' clocks
are measured at ~0 in the same run. The positive case across namespaced hosts is
tests/test_multihost.py (the link-cut session prints every service's clock, then runs).
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from hil.transport.clock_sync import (
    OffsetEstimate,
    clock_problems,
    default_max_offset_ns,
)

ROOT = Path(__file__).resolve().parent.parent
MS = 1_000_000


def test_default_limit_is_a_quarter_period():
    assert default_max_offset_ns(0.005) == 1_250_000
    with pytest.raises(ValueError, match="control period"):
        default_max_offset_ns(0.0)


def test_only_an_offset_proven_beyond_the_limit_is_a_problem():
    limit = 1_250_000
    ok = {"plant": OffsetEstimate(1_400_000, 400_000, 8),  # 1.4 ms ± 0.2 ms: could be 1.2 ms, not proven
          "controller": OffsetEstimate(-300_000, 600_000, 8)}
    assert clock_problems(ok, limit) == []
    bad = {"platform": OffsetEstimate(-50 * MS, 600_000, 8), "recorder": None}
    problems = clock_problems(bad, limit)
    assert problems[0].startswith("platform: clock -50.000 ms (± 0.300 ms) from the runner's, more than 1.25 ms")
    assert problems[1] == "recorder: no answer to the clock ping"


@pytest.mark.slow
def test_real_time_run_refuses_a_service_whose_clock_is_off(tmp_path):
    env = dict(os.environ, HIL_FAKE_CLOCK_OFFSET_NS=f"platform={50 * MS}")
    done = subprocess.run([sys.executable, "-m", "hil.cli.main", "run", "paper-c", "--mode", "real-time",
                           "--set", "duration_s=1", "--out", str(tmp_path / "clock.mcap")],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=180)
    out = done.stdout + done.stderr
    assert done.returncode == 1, out
    clocks = {m.group(1): float(m.group(2)) for m in re.finditer(r"^clock (\w+)@\S+: ([-+][0-9.]+) ms", out, re.M)}
    assert set(clocks) == {"controller", "plant", "platform", "recorder"}, out
    assert abs(clocks["platform"] - 50.0) < 2.0, clocks  # measured through Zenoh, not read from the env
    assert all(abs(v) < 2.0 for k, v in clocks.items() if k != "platform"), clocks
    assert re.search(r"real-time session not started: clocks disagree \(platform: clock \+(49|50)\.\d+ ms", out), out
    assert "session start t0_ns" not in out and not re.search(r"^armed", out, re.M), out  # before t0, before arming
