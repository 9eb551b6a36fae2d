"""`hil arm | disarm | estop | setpoint | status` against a running real-time session."""
from __future__ import annotations

import numpy as np
import pytest

from hil.recording.reader import open_recording
from test_realtime_support import sessions  # noqa: F401  (fixture)
from test_realtime_support import Session, not_armed_is_still, segments, unexplained_safe

pytestmark = pytest.mark.slow


def test_operator_drives_the_arm_state_and_the_setpoint(tmp_path, free_port, sessions):
    s = sessions(free_port(), tmp_path / "op.mcap", "--no-arm", duration_s=11.0)
    events = s.open_events()
    try:
        s.wait_running(until_t_s=0.5)
        st = s.hil("status")
        assert st.returncode == 0, st.stderr
        for service in ("platform", "controller", "plant", "recorder"):
            assert any(line.startswith(service) and " yes " in line for line in st.stdout.splitlines()), st.stdout
        plant_line = next(line for line in st.stdout.splitlines() if line.startswith("plant"))
        plant_rate_hz = float(plant_line.split()[2])  # columns: service, live, rate Hz, ...
        assert plant_rate_hz == pytest.approx(200.0, abs=1.0), st.stdout

        s.wait_line(r"progress t=(1\.[5-9]|[2-9])", 10)  # a second and more, disarmed
        r = s.hil("arm")
        assert r.returncode == 0 and "armed" in r.stdout, r.stdout + r.stderr

        far = s.hil("setpoint", "3.0", "0.5")
        assert far.returncode == 1 and "Traceback" not in far.stderr
        assert "[3.000, 0.500]" in far.stderr and "reach" in far.stderr, far.stderr
        low = s.hil("setpoint", "0.5", "-0.5")
        assert low.returncode == 1 and "q1" in low.stderr and "joint limit" in low.stderr, low.stderr
        ok = s.hil("setpoint", "1.3", "0.8", "--duration-s", "2.0")
        assert ok.returncode == 0 and "minimum-jerk move from" in ok.stdout, ok.stdout + ok.stderr
        move_t = float(ok.stdout.split("at t = ")[1].split(" s")[0])

        s.wait_line(r"progress t=([6-9]|1\d)", 15)
        r = s.hil("estop")
        assert r.returncode == 0 and "safe_entered" in r.stdout or "estop" in r.stdout, r.stdout + r.stderr
        events.wait("plant", "safe_entered", 5)
        r = s.hil("arm")
        assert r.returncode == 0, r.stderr
        events.wait("plant", "armed", 5)
        s.wait_line(r"progress t=(8|9|1\d)", 10)
        r = s.hil("disarm")
        assert r.returncode == 0 and "disarmed" in r.stdout, r.stdout + r.stderr
    finally:
        events.close()
    assert s.finish(40) == 0, s.stderr
    gone = s.hil("arm", "--timeout-s", "0.5")
    assert gone.returncode == 3 and "Traceback" not in gone.stderr

    rec = open_recording(tmp_path / "op.mcap")
    states = rec.stream("hil/local/plant/state")
    arm = list(states["arm_state"])
    runs = [value for value, _a, _b in segments(arm)]
    # DISARMED, ARMED, SAFE (e-stop), ARMED, DISARMED; a stalled host may add a (deadman) SAFE in between.
    assert runs[:3] == ["DISARMED", "ARMED", "SAFE"] and runs[-2:] == ["ARMED", "DISARMED"], runs
    assert len(runs) == 5 or not unexplained_safe(rec), unexplained_safe(rec)
    not_armed_is_still(states)  # no motion before the arm, none in SAFE, none after the disarm
    q = np.asarray(states["q"])
    first_arm = arm.index("ARMED")
    assert np.max(np.abs(q[:first_arm, :3] - q[0, :3])) < 2e-3  # closed load-holding valves: the crane holds
    # The controller moved its reference to the setpoint (global frame) from where it was.
    status = rec.stream("hil/local/controller/status")
    t = np.asarray(status["header.t"])
    heave = np.interp(t, np.asarray(states["header.t"]), np.asarray(states["heave"]))
    x_ref_global = np.asarray(status["x_ref"]) + np.column_stack([np.zeros_like(heave), heave])
    before = x_ref_global[t < move_t - 0.05]
    after = x_ref_global[(t > move_t + 2.1) & (t < move_t + 3.0)]
    assert np.allclose(before[-1], [1.2, 0.9], atol=0.02)
    assert np.allclose(after.mean(axis=0), [1.3, 0.8], atol=0.02)


class _Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def nap(self, seconds: float) -> None:
        self.now += seconds


def test_an_operator_request_answered_by_no_route_yet_is_asked_again_until_its_timeout():
    """Just after a service reconnects the router may know no queryable of it yet: the query comes back empty at
    once. It is asked again (every ASK_AGAIN_S) until the timeout; an empty answer that took the whole timeout
    is final (nobody answered), so a request is never sent twice to a service that heard it."""
    from hil.cli.operator import ASK_AGAIN_S, ask_until_answered

    clock = _Clock()
    asked = []

    def route_after_three(timeout_s):  # empty at once three times, then the answer
        asked.append(timeout_s)
        return [b"reply"] if len(asked) > 3 else []

    assert ask_until_answered(route_after_three, 2.0, clock, clock.nap) == [b"reply"]
    assert len(asked) == 4 and asked[0] == 2.0 and asked[-1] == pytest.approx(2.0 - 3 * ASK_AGAIN_S)

    clock, asked = _Clock(), []

    def silent(timeout_s):  # a route to a service that does not answer: the whole timeout, then nothing
        asked.append(timeout_s)
        clock.now += timeout_s
        return []

    assert ask_until_answered(silent, 2.0, clock, clock.nap) == [] and asked == [2.0]

    clock, asked = _Clock(), []

    def never_routed(timeout_s):
        asked.append(timeout_s)
        return []

    assert ask_until_answered(never_routed, 0.5, clock, clock.nap) == [] and clock.now <= 0.5 + 1e-9
    assert len(asked) == round(0.5 / ASK_AGAIN_S)  # asked again until the timeout, then given up
