"""Faults in a real-time session: bad commands, re-arm, kill -9 of each service, recorder recovery.

Real processes on loopback with explicit free ports; waits on events and printed lines, never sleeps.
"""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import zenoh
from test_realtime_support import (
    ROOT,
    Session,
    not_armed_is_still,
    segments,
    sessions,  # noqa: F401  (fixture)
    unexplained_safe,
)

from hil.messages.heave_hil_pb2 import ValveCommand
from hil.recording.reader import open_recording
from hil.testing import hostile
from hil.transport.config import ZenohEndpoints, make_zenoh_config
from hil.transport.qos import publisher_qos

pytestmark = pytest.mark.slow


def _command(u, t_s: float, seq: int) -> bytes:
    return ValveCommand(header={"t": t_s, "seq": seq, "boot": "intruder", "publish_time_ns": time.time_ns(),
                                "stream": "controller/command"},  # well formed: only its values are hostile
                        u=u, measurement_seq=seq).SerializeToString()


def test_bad_commands_are_refused_counted_and_rearm_resets_integrators(tmp_path, free_port, sessions):
    s = sessions(free_port(), tmp_path / "bad.mcap", scenario="paper-a", duration_s=8.0)
    events = s.open_events()
    intruder = zenoh.open(make_zenoh_config(ZenohEndpoints(mode="client", connect=(s.endpoint,))))
    try:
        pub = intruder.declare_publisher("hil/local/controller/command", **publisher_qos("real-time", True))
        s.wait_running(until_t_s=2.0)
        pub.put(_command([math.nan, 0.0, 0.0], 2.0, 10_000))
        first = events.wait("plant", "invalid_input", 5)
        assert "not finite" in first.detail
        safe = events.wait("plant", "safe_entered", 5)
        if "stale_command" in safe.detail and safe.header.t < 2.0:
            # The deadman rightly tripped on a start-up stall before the intruder spoke: this run
            # cannot show the bad-command path (docs/realtime.md, "stalls"); others do.
            pytest.skip(f"host stalled at start-up, before the bad command: {safe.detail}")
        assert "invalid_input" in safe.detail
        pub.put(_command([1.5, 0.0, 0.0], safe.header.t, 10_001))
        assert "outside [-1, 1]" in events.wait("plant", "invalid_input", 5).detail
        pub.put(b"\xff\xff\xff\xff garbage")
        assert "wrong schema" in events.wait("plant", "invalid_input", 5).detail
        s.wait_line(r"progress t=([4-9])", 10)
        r = s.hil("arm")
        assert r.returncode == 0, r.stderr
        armed = events.wait("plant", "armed", 5)
    finally:
        events.close()
        intruder.close()
    assert s.finish(40) == 0, s.stderr

    rec = open_recording(tmp_path / "bad.mcap")
    states = rec.stream("hil/local/plant/state")
    arm = list(states["arm_state"])
    runs = [v for v, _a, _b in segments(arm)]
    assert runs[:4] == ["DISARMED", "ARMED", "SAFE", "ARMED"], runs
    assert len(runs) == 4 or not unexplained_safe(rec), unexplained_safe(rec)  # later: only a stalled machine
    u = np.asarray(states["u_applied"])
    assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= 1.0)  # nothing refused was ever applied
    not_armed_is_still(states)  # SAFE until the operator's arm: valves neutral, load-holding closed
    health = [h for h in rec.stream("hil/local/plant/health")]
    assert health[-1].rejected_inputs >= 3
    # The operator's re-arm restarts the controller's integrators: the swing-damping offset starts from 0.
    status = rec.stream("hil/local/controller/status")
    t = np.asarray(status["header.t"])
    offset = np.asarray(status["lqr_offset"])
    before = offset[t < safe.header.t][-1]
    after = offset[t >= armed.header.t][0]
    assert abs(before) > 5e-3 and abs(after) < 1e-3, (before, after)


def test_another_boots_command_is_refused_and_no_refusal_hides_another(tmp_path, free_port, sessions):
    """ARMED: a well-formed command of the current session time and measurement from another boot (a second
    controller process) is refused, named with both boots, and never applied; then refused commands all naming
    one measurement_seq, in a burst (so several in one period), are each counted (they were once keyed by it)."""
    burst = 40
    s = sessions(free_port(), tmp_path / "boot.mcap", scenario="paper-a", duration_s=5.0)
    events = s.open_events()
    intruder = zenoh.open(make_zenoh_config(ZenohEndpoints(mode="client", connect=(s.endpoint,))))
    try:
        # BLOCK: none is dropped on the way, so the adapter must count each one
        pub = intruder.declare_publisher("hil/local/controller/command", congestion_control=zenoh.CongestionControl.BLOCK)
        s.wait_running(until_t_s=2.0)
        now_s = hostile.session_clock("".join(s.stdout))
        sent_t = now_s()
        pub.put(hostile.command_of_now(sent_t))
        safe = events.wait("plant", "safe_entered", 5)
        if "stale_command" in safe.detail and safe.header.t < sent_t:
            pytest.skip(f"host stalled before the other boot's command (the adapter was SAFE already): {safe.detail}")
        refusal = events.wait("plant", "invalid_input", 5)  # said before the SAFE it caused
        mseq = int(now_s() / hostile.CONTROL_PERIOD_S)
        for _ in range(burst):
            pub.put(_command([2.0, 0.0, 0.0], now_s(), mseq))  # out of range; one measurement_seq for all
    finally:
        events.close()
        intruder.close()
    assert s.finish(40) == 0, s.stderr
    rec = open_recording(tmp_path / "boot.mcap")
    (controller_boot,) = {b for b in rec.stream("hil/local/controller/command")["header.boot"]
                          if b not in hostile.HOSTILE_BOOTS}
    assert f"from boot {hostile.RESTARTED_BOOT!r}, not the armed controller's {controller_boot!r}" in refusal.detail
    assert "invalid_input" in safe.detail
    states = rec.stream("hil/local/plant/state")
    assert not np.any(np.asarray(states["u_applied"]) == hostile.HOSTILE_U)  # never on the valves
    assert list(rec.stream("hil/local/plant/health"))[-1].rejected_inputs == 1 + burst  # each one, once


@pytest.mark.parametrize("victim", ["controller", "platform", "plant", "recorder"])
def test_kill_9_of_a_service_leaves_a_recording_that_shows_it(tmp_path, free_port, sessions, victim):
    out = tmp_path / "kill.mcap"
    s = sessions(free_port(), out, duration_s=6.0)
    s.wait_running(until_t_s=1.5)
    killed_ns = time.time_ns()
    os.kill(s.pid_of(victim), signal.SIGKILL)
    code = s.finish(40)
    assert code == 1 and f"{victim} exited with -9" in s.stderr, s.stderr

    if victim == "recorder":
        torn = open_recording(out)
        assert torn.truncated and len(torn.stream("hil/local/plant/state")) > 100  # readable up to the last flush
        r = subprocess.run([sys.executable, "-m", "hil.cli.main", "recover", str(out), "--out", str(tmp_path / "fixed.mcap")],
                           cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert r.returncode == 0, r.stderr
        fixed = open_recording(tmp_path / "fixed.mcap")
        assert not fixed.truncated
        last_ns = max(int(fixed.stream(tp).log_time_ns.max()) for tp in fixed.topics if len(fixed.stream(tp)))
        lost_s = (killed_ns - last_ns) / 1e9
        assert -0.05 < lost_s <= 0.1, f"{lost_s * 1e3:.0f} ms lost"
        return

    rec = open_recording(out)
    assert not rec.truncated  # the recorder closed it cleanly
    events = [(e.source, e.kind, e.detail) for e in rec.stream("hil/local/events")]
    assert any(src == "recorder" and kind == "liveliness_lost" and detail.startswith(victim)
               for src, kind, detail in events), events
    states = rec.stream("hil/local/plant/state")
    t = np.asarray(states["header.t"])
    if victim == "controller":
        safe = [d for src, k, d in events if src == "plant" and k == "safe_entered"]
        assert safe and ("liveliness" in safe[0] or "stale" in safe[0]), events
        assert list(states["arm_state"])[-1] == "SAFE"
        not_armed_is_still(states)
    elif victim == "platform":
        assert any(src == "plant" and "platform/state" in d for src, _k, d in events), events
        assert t[-1] > 5.0  # the plant ran on, holding the last platform state
    else:  # plant: its streams end near the kill; everything before it is in the file
        start = rec.stream("hil/local/runner/start").messages[0].t0_ns
        assert abs(t[-1] - (killed_ns - start) / 1e9) < 0.1
        assert list(states["header.seq"]) == list(range(len(t)))
