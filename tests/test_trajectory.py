"""Tool-point references: minimum jerk, and the swing-free move planned for the payload."""
from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import Phase, given, settings
from hypothesis import strategies as st

from crane_controller.trajectory import (CORRECTION_DT_S, MinimumJerkMove, TrackingLoop, correction_tail_s, hold,
                                         swing_free)

MOVE = MinimumJerkMove((1.0, 1.0), (1.4, 0.7), 2.0, 5.0)
LENGTH = 0.505  # J_P / (m Lc) of the reference payload
LOOP = TrackingLoop(15.0, 0.7, 0.0025, 0.03, 8.0, 10.0)  # the reference rig's valves, the default gains


@functools.cache
def corrected_move():
    return swing_free(MOVE, LENGTH, 0.055, loop=LOOP)


def test_minimum_jerk_endpoints_and_peak_acceleration():
    assert MOVE.at(0.0).position_m == (1.0, 1.0) and MOVE.at(10.0).position_m == pytest.approx((1.4, 0.7))
    t = np.linspace(2.0, 7.0, 5001)
    a1 = np.array([MOVE.at(x).accel_mps2[0] for x in t])
    assert np.max(np.abs(a1)) == pytest.approx(5.7735 * 0.4 / 25.0, rel=1e-3)
    assert hold((1.0, 2.0)).at(3.0).velocity_mps == (0.0, 0.0)


@pytest.mark.parametrize("ramp,lean_factor", [(0.03, 0.8), (0.055, 0.85), (0.1, 0.9), (0.25, 1.3)])
def test_swing_free_move_reaches_the_end_at_rest_with_a_lower_peak_lean(ramp, lean_factor):
    """Short ramps approach bang-bang (4 D/T^2 against minimum jerk's 5.77); long ones lose that."""
    mv = swing_free(MOVE, LENGTH, ramp)
    end = mv.at(7.0)
    assert end.position_m == pytest.approx((1.4, 0.7), abs=1e-6)
    assert end.velocity_mps == pytest.approx((0.0, 0.0), abs=1e-9)
    t = np.linspace(1.9, 7.1, 4001)
    lean = np.array([mv.lean(x)[0] for x in t])
    assert abs(lean[0]) == 0.0 and abs(lean[-1]) == 0.0
    minimum_jerk_lean = 5.7735 * 0.4 / 25.0 / 9.81
    assert np.max(np.abs(lean)) < minimum_jerk_lean * lean_factor


def test_the_tool_path_is_the_flat_output_relation():
    """x_P1 = y + (l / g) y'' and the planned lean is -y''/g: the payload's lean follows from the path."""
    mv = swing_free(MOVE, LENGTH, 0.055)
    for t in (2.3, 3.1, 4.5, 6.2):
        y, yd, ydd, yddd, _, _ = mv._y(t)
        assert mv.at(t).position_m[0] == pytest.approx(y + LENGTH / 9.81 * ydd)
        assert mv.lean(t) == pytest.approx((-ydd / 9.81, -yddd / 9.81))


@settings(max_examples=40, deadline=None)
@given(st.floats(1.5, 7.5))
def test_the_planned_tool_stays_on_the_line(t):
    """x2 follows x1 along the line, so the plan itself never leaves it (only tracking can)."""
    mv = corrected_move()
    (x1, x2), (v1, v2), (a1, a2), _ = mv.planned(t)
    normal = np.array([0.6, 0.8])  # unit normal of (0.4, -0.3)
    assert abs((np.array([x1, x2]) - np.array([1.0, 1.0])) @ normal) < 1e-12
    assert abs(np.array([v1, v2]) @ normal) < 1e-12 and abs(np.array([a1, a2]) @ normal) < 1e-12
    ref = mv.at(t)  # the corrected velocity reference is along the line too
    assert abs(np.array(ref.velocity_mps) @ normal) < 1e-12


def test_a_vertical_line_is_not_planned_for_the_payload():
    with pytest.raises(ValueError, match="x1 travel"):
        swing_free(MinimumJerkMove((1.0, 1.0), (1.0, 0.7), 2.0, 5.0), LENGTH, 0.06)


@settings(max_examples=30)
@given(st.floats(2.0, 6.99))
def test_swing_free_reference_is_smooth(t):
    mv = swing_free(MOVE, LENGTH, 0.055)
    h = 1e-5
    p0, p1 = mv.at(t - h), mv.at(t + h)
    assert (p1.position_m[0] - p0.position_m[0]) / (2 * h) == pytest.approx(mv.at(t).velocity_mps[0], abs=1e-3)
    # The tables are linear between 1.25 ms samples: the fast ramp terms differ from the slope by that much.
    assert (p1.velocity_mps[0] - p0.velocity_mps[0]) / (2 * h) == pytest.approx(mv.at(t).accel_mps2[0], abs=0.02)


def test_ramp_out_of_range_is_refused():
    with pytest.raises(ValueError, match="ramp"):
        swing_free(MOVE, LENGTH, 0.4)


def loop_response(loop: TrackingLoop, t: np.ndarray, position: np.ndarray, velocity: np.ndarray,
                  accel: np.ndarray) -> np.ndarray:
    """The tool position the nominal loop gives for a reference (position, velocity, accel), from rest.

    Per axis, as controller.step_on runs it: the command xd_c = v_r + lead a_r + kp (x_r - x) (kp = 8,
    the tool-point gain), its integral the joint reference q_r, the valve command
    v_cmd = xd_c + Kp (q_r - x) + Ki int(q_r - x), and the tool's velocity the command through the
    spools' 2nd-order lag and the half-period hold (a 1st-order lag of that delay here). The loop is linear
    and the sampled reference linear between samples, so it is solved exactly (scipy.signal.lsim, first-order
    hold), independently of the planner's polynomial algebra (LSODA at rtol 1e-9 gave the same to 5e-10 m, at
    40x the cost). State s = (x, q_r, int(q_r - x), spool, spool rate, hold), input (x_r, v_r, a_r), as
    deviations from rest at the first position (an equilibrium of the loop).
    """
    from scipy import signal

    w = 2.0 * np.pi * loop.spool_natural_freq_hz
    z, d, kp = loop.spool_damping, loop.hold_delay_s, 8.0
    lead, gp, gi = loop.path_lead_s, loop.pid_kp_per_s, loop.pid_ki_per_s2
    a, b = np.zeros((6, 6)), np.zeros((6, 3))
    a[0, 3] = 1.0  # x' = spool
    a[1, 0], b[1] = -kp, (kp, 1.0, lead)  # q_r' = xd_c
    a[2, 0], a[2, 1] = -1.0, 1.0  # the PID's integral
    a[3, 4] = 1.0
    a[4, 3], a[4, 4], a[4, 5] = -w * w, -2.0 * z * w, w * w  # the spools' 2nd-order lag of the held command
    a[5, 0], a[5, 1], a[5, 2], a[5, 5] = (-kp - gp) / d, gp / d, gi / d, -1.0 / d  # hold' = (v_cmd - hold) / d
    b[5] = np.array([kp, 1.0, lead]) / d
    u = np.column_stack([position - position[0], velocity, accel])
    _, x, _ = signal.lsim((a, b, np.eye(6)[:1], np.zeros((1, 3))), u, t, interp=True)
    return position[0] + x


@pytest.mark.parametrize("ramp", [0.03, 0.06])
def test_the_corrected_reference_through_the_nominal_loop_reproduces_the_plan(ramp):
    """The planner's velocity correction is the loop's inverse: through the loop model the tool follows
    the plan (its quick moves at each ramp included) to a few micrometres, where the plain reference
    misses by a millimetre (the lead and the PID lift the 3-10 Hz band up to 2x)."""
    t = np.arange(1.9, 8.0, 0.0005)
    corrected, plain = swing_free(MOVE, LENGTH, ramp, loop=LOOP), swing_free(MOVE, LENGTH, ramp)
    plan = np.array([corrected.planned(x)[0][0] for x in t])
    errors = {}
    for name, mv in (("corrected", corrected), ("plain", plain)):
        refs = [mv.at(x) for x in t]
        pos, vel, acc = (np.array([getattr(r, f)[0] for r in refs]) for f in ("position_m", "velocity_mps", "accel_mps2"))
        errors[name] = np.max(np.abs(loop_response(LOOP, t, pos, vel, acc) - plan))
    assert errors["corrected"] < 0.02e-3 if ramp > 0.05 else errors["corrected"] < 0.05e-3
    assert errors["plain"] > 10.0 * errors["corrected"]


@settings(max_examples=8, deadline=None, phases=(Phase.explicit, Phase.generate))
@given(st.floats(8.0, 30.0), st.floats(0.3, 1.0), st.floats(0.0, 0.05), st.floats(4.0, 20.0), st.floats(2.0, 30.0))
def test_the_correction_inverts_any_such_loop_and_dies_out_after_the_move(freq_hz, damping, lead_s, kp, ki):
    """Property: for any spool lag, lead and PID gains the corrected reference brings the modelled tool
    onto the plan, and the correction's tail (the PID's slow mode) has died out where the table ends."""
    loop = TrackingLoop(freq_hz, damping, 0.0025, lead_s, kp, ki)
    mv = swing_free(MOVE, LENGTH, 0.06, loop=loop)
    t = np.arange(1.9, 8.0, 0.001)
    refs = [mv.at(x) for x in t]
    pos, vel, acc = (np.array([getattr(r, f)[0] for r in refs]) for f in ("position_m", "velocity_mps", "accel_mps2"))
    plan = np.array([mv.planned(x)[0][0] for x in t])
    assert np.max(np.abs(loop_response(loop, t, pos, vel, acc) - plan)) < 0.05e-3
    assert max(abs(v) for v in mv.correction[-int(0.5 / CORRECTION_DT_S):]) < 1e-6  # m/s, the last 0.5 s
    assert mv.at(MOVE.start_s + MOVE.duration_s + correction_tail_s(loop) + 0.01).velocity_mps == (0.0, 0.0)


def test_without_a_loop_the_velocity_reference_is_the_plans():
    mv = swing_free(MOVE, LENGTH, 0.06)
    for t in (2.1, 4.5, 6.9):
        assert mv.at(t).velocity_mps == mv.planned(t)[1]
