"""Did the session do its job? hil.review.verdict on analytic timelines, and `hil run` ending SAFE by no plan."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from hil.review.verdict import SafeEntry, judge, planned_from_s, stretches

DT = 0.005
STALE = "stale_command: command t = 0.3600 s is 0.0200 s old at plant t = 0.3800 s (> 3 periods = 0.0150 s); valves neutral"


def timeline(armed_from: int, safe_from: int | None, n: int = 1000):
    t = [k * DT for k in range(n)]
    states = ["DISARMED" if k < armed_from else ("SAFE" if safe_from is not None and k >= safe_from else "ARMED")
              for k in range(n)]
    return t, states


def test_an_unplanned_safe_fails_with_the_summary_the_operator_reads():
    t, states = timeline(20, 76)
    v = judge(t, states, [SafeEntry(76 * DT, STALE)], deadline_missed=None, planned_from=None, max_missed_fraction=0.001)
    assert not v.ok and v.failures[0].startswith("SAFE at t = 0.380 s by no plan of the scenario: stale_command")
    assert v.summary == "ended SAFE at t = 0.380 s: stale command; armed 5.6 % of the session"
    assert v.safe_intervals == ((76 * DT, 999 * DT),)


def test_a_safe_the_scenario_planned_or_the_operator_asked_for_is_no_failure():
    t, states = timeline(20, 600)
    drill = [SafeEntry(600 * DT, "stale_command: ...; valves neutral")]
    assert judge(t, states, drill, deadline_missed=None, planned_from=2.5, max_missed_fraction=0.001).ok
    assert not judge(t, states, drill, deadline_missed=None, planned_from=3.5, max_missed_fraction=0.001).ok  # before it
    estop = [SafeEntry(600 * DT, "estop: operator e-stop; valves neutral, load-holding valves closed")]
    v = judge(t, states, estop, deadline_missed=None, planned_from=None, max_missed_fraction=0.001)
    assert v.ok and v.summary.startswith("ended SAFE at t = 3.000 s: estop;")
    assert planned_from_s([("inject", 1.0), ("stream_fault", 4.0), ("kill", 3.0)]) == 3.0
    assert planned_from_s([("setpoint", 1.0)]) is None


@pytest.mark.parametrize("missed, ok", [(0, True), (1, True), (2, False), (40, False)])
def test_missed_deadlines_fail_past_the_scenarios_fraction(missed, ok):
    t, states = timeline(0, None)
    flags = [i < missed for i in range(1000)]
    v = judge(t, states, [], deadline_missed=flags, planned_from=None, max_missed_fraction=0.001)
    assert v.ok is ok and v.missed_fraction == missed / 1000
    assert v.summary.endswith(f"{missed / 10:.2f} % of deadlines missed")
    if not ok:
        assert f"missed {missed} of 1000 deadlines" in v.failures[0]


def test_nothing_recorded_or_never_armed_is_a_failure_unless_no_arm_was_asked():
    assert judge([], [], [], deadline_missed=None, planned_from=None, max_missed_fraction=0.001).failures == (
        "no control period was recorded",)
    t, states = timeline(2000, None)
    assert not judge(t, states, [], deadline_missed=None, planned_from=None, max_missed_fraction=0.001).ok
    assert judge(t, states, [], deadline_missed=None, planned_from=None, max_missed_fraction=0.001,
                 armed_expected=False).ok


def test_stretches_of_a_state():
    assert stretches([0, 1, 2, 3, 4, 5], ["A", "S", "S", "A", "S", "S"], "S") == ((1, 2), (4, 5))
    assert stretches([], [], "S") == ()


@pytest.mark.slow
def test_hil_run_that_goes_safe_by_no_plan_exits_non_zero_with_one_summary_line(tmp_path, free_port):
    """The controller stopped (SIGSTOP) for 100 ms after the arm: a stale command, SAFE for the rest of the session."""
    from test_realtime_support import take_turn

    root = Path(__file__).resolve().parents[1]
    with take_turn():
        runner = subprocess.Popen([sys.executable, "-m", "hil.cli.main", "run", "paper-c", "--mode", "real-time",
                                   "--set", "duration_s=3", "--listen", f"tcp/127.0.0.1:{free_port()}",
                                   "--out", str(tmp_path / "safe.mcap")], cwd=root, text=True,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        lines = []
        controller = None
        for line in runner.stdout:
            lines.append(line)
            if line.startswith("started controller pid="):
                controller = int(line.split("pid=")[1])
            # Past the first command's allowance (40 periods after the arm): the 3-period deadman applies.
            if line.startswith("progress t=") and float(line.split("=")[1]) >= 1.0 and controller is not None:
                os.kill(controller, signal.SIGSTOP)
                threading.Timer(0.1, os.kill, (controller, signal.SIGCONT)).start()
                controller = None
        err = runner.stderr.read()
        code = runner.wait(120)
    out = "".join(lines)
    assert code == 1, out + err
    summary = [line for line in lines if line.startswith("hil run: ended SAFE at t = ")]
    assert len(summary) == 1 and ": stale command; armed " in summary[0], out
    assert "hil run: FAILED: SAFE at t = " in err and "by no plan of the scenario: stale_command" in err, err
    assert "Traceback" not in out + err
