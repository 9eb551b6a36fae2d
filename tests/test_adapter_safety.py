"""The plant adapter's arm state machine: analytic tables, one fault at a time."""
from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hil.safety.state_machine import (
    INITIAL,
    ZERO_U,
    ArmState,
    CommandIn,
    OperatorRequest,
    SafetyConfig,
    SafetyInputs,
    SafetyState,
    step,
)

DT = 0.005
CFG = SafetyConfig(control_period_s=DT, q_min=(0.3, 0.0, 0.0), q_max=(1.9, 2.0, 0.5), pressure_max_Pa=20e6)
GOOD_Q = (1.0, 1.0, 0.25)
GOOD_P = (10e6, 10e6, 10e6)
U = (0.1, -0.2, 0.3)


def armed(t: float = 0.0) -> SafetyState:
    state, out = step(CFG, INITIAL, SafetyInputs(t, operator=OperatorRequest.ARM))
    assert out.arm_state is ArmState.ARMED and out.reset_integrators
    state, out = step(CFG, state, SafetyInputs(t, command=CommandIn(t, U), joints=GOOD_Q, pressures_Pa=GOOD_P))
    assert out.u_applied == U and out.load_holding_open
    return state


def kinds(out) -> list[str]:
    return [e.kind for e in out.events]


def test_starts_disarmed_and_applies_nothing():
    state, out = step(CFG, INITIAL, SafetyInputs(0.0, command=CommandIn(0.0, U)))
    assert out.arm_state is ArmState.DISARMED
    assert out.u_applied == ZERO_U and not out.load_holding_open and not out.reset_integrators


def test_arm_resets_integrators_and_emits_event():
    state, out = step(CFG, INITIAL, SafetyInputs(0.0, operator=OperatorRequest.ARM))
    assert out.reset_integrators and kinds(out) == ["armed"]
    assert out.u_applied == ZERO_U  # no command since the arm yet


def test_arm_refused_without_controller():
    state, out = step(CFG, INITIAL, SafetyInputs(0.0, operator=OperatorRequest.ARM, controller_alive=False))
    assert out.arm_state is ArmState.DISARMED and "refused" in out.events[0].detail


@pytest.mark.parametrize("now_s, safe", [
    (0.0, False), (3 * DT, False), (3 * DT + 1e-6, True), (10 * DT, True),
])
def test_stale_command_by_plant_clock(now_s, safe):
    state = armed(0.0)
    state, out = step(CFG, state, SafetyInputs(now_s, joints=GOOD_Q, pressures_Pa=GOOD_P))
    assert (out.arm_state is ArmState.SAFE) == safe
    if safe:
        assert kinds(out) == ["stale_command", "safe_entered"] and out.u_applied == ZERO_U
        assert not out.load_holding_open and "periods" in out.events[0].detail
    else:
        assert out.u_applied == U


@pytest.mark.parametrize("periods, safe", [(4, False), (40, False), (41, True)])
def test_no_command_after_arm_goes_stale_after_the_first_command_allowance(periods, safe):
    state, _ = step(CFG, INITIAL, SafetyInputs(1.0, operator=OperatorRequest.ARM))
    _, out = step(CFG, state, SafetyInputs(1.0 + periods * DT))
    assert (out.arm_state is ArmState.SAFE) == safe
    if safe:
        assert "after arming" in out.events[0].detail and "40 periods" in out.events[0].detail
    else:
        assert out.u_applied == ZERO_U  # waiting for the first command: valves neutral


def test_once_commands_flow_the_three_period_deadman_applies():
    state = armed(1.0)  # a command at t = 1.0 after the arm
    _, out = step(CFG, state, SafetyInputs(1.0 + 4 * DT, joints=GOOD_Q, pressures_Pa=GOOD_P))
    assert out.arm_state is ArmState.SAFE and "3 periods" in out.events[0].detail


def test_first_command_allowance_is_never_shorter_than_the_deadman():
    cfg = SafetyConfig(control_period_s=DT, q_min=(0, 0, 0), q_max=(1, 1, 1), pressure_max_Pa=1.0,
                       stale_periods=50, first_command_periods=2)
    assert cfg.first_command_within_s == pytest.approx(50 * DT)


@pytest.mark.parametrize("cmd, why", [
    (CommandIn(0.0, (math.nan, 0.0, 0.0)), "not finite"),
    (CommandIn(0.0, (0.0, math.inf, 0.0)), "not finite"),
    (CommandIn(0.0, (0.0, 0.0, 1.01)), "outside [-1, 1]"),
    (CommandIn(0.0, (-1.5, 0.0, 0.0)), "outside [-1, 1]"),
    (CommandIn(0.0, (0.0, 0.0)), "2 elements"),
    (CommandIn(0.0, (), schema_error="not a heave_hil.ValveCommand"), "wrong schema"),
])
def test_invalid_command_rejected_counted_never_applied(cmd, why):
    state = armed(0.0)
    state, out = step(CFG, state, SafetyInputs(0.0, command=cmd))
    assert out.arm_state is ArmState.SAFE and out.u_applied == ZERO_U
    assert kinds(out) == ["invalid_input", "safe_entered"] and why in out.events[0].detail
    assert state.rejected == 1 and state.command_u == U  # the refused values are never stored


def test_full_scale_command_accepted():
    state = armed(0.0)
    _, out = step(CFG, state, SafetyInputs(DT, command=CommandIn(DT, (1.0, -1.0, 1.0 + 1e-12))))
    assert out.arm_state is ArmState.ARMED and out.u_applied == (1.0, -1.0, 1.0 + 1e-12)


def test_invalid_command_while_disarmed_is_counted():
    state, out = step(CFG, INITIAL, SafetyInputs(0.0, command=CommandIn(0.0, (2.0, 0.0, 0.0))))
    assert out.arm_state is ArmState.DISARMED and state.rejected == 1 and kinds(out) == ["invalid_input"]


@pytest.mark.parametrize("joints, pressures, text", [
    ((0.29, 1.0, 0.25), GOOD_P, "q1"),
    ((1.0, 2.01, 0.25), GOOD_P, "q2"),
    ((1.0, 1.0, -0.01), GOOD_P, "q3"),
    ((1.0, 1.0, math.nan), GOOD_P, "q3"),
    (GOOD_Q, (10e6, 21e6, 10e6), "pressure 2"),
])
def test_limits(joints, pressures, text):
    state = armed(0.0)
    _, out = step(CFG, state, SafetyInputs(DT, command=CommandIn(DT, U), joints=joints, pressures_Pa=pressures))
    assert out.arm_state is ArmState.SAFE and kinds(out) == ["limit", "safe_entered"]
    assert text in out.events[0].detail and out.u_applied == ZERO_U


def test_within_margin_is_not_a_limit():
    state = armed(0.0)
    _, out = step(CFG, state, SafetyInputs(DT, command=CommandIn(DT, U), joints=(0.296, 2.004, 0.504)))
    assert out.arm_state is ArmState.ARMED


def test_liveliness_lost():
    state = armed(0.0)
    _, out = step(CFG, state, SafetyInputs(DT, command=CommandIn(DT, U), controller_alive=False))
    assert out.arm_state is ArmState.SAFE and kinds(out) == ["liveliness_lost", "safe_entered"]


def test_estop_from_armed_and_from_disarmed():
    _, out = step(CFG, armed(0.0), SafetyInputs(DT, operator=OperatorRequest.ESTOP))
    assert out.arm_state is ArmState.SAFE and kinds(out) == ["estop", "safe_entered"]
    _, out = step(CFG, INITIAL, SafetyInputs(DT, operator=OperatorRequest.ESTOP))
    assert out.arm_state is ArmState.SAFE


def test_safe_stays_safe_until_arm_and_disarm_goes_disarmed():
    state = armed(0.0)
    state, out = step(CFG, state, SafetyInputs(DT, controller_alive=False))
    assert out.arm_state is ArmState.SAFE
    # Fresh, valid commands do not re-arm it.
    for k in range(2, 6):
        state, out = step(CFG, state, SafetyInputs(k * DT, command=CommandIn(k * DT, U)))
        assert out.arm_state is ArmState.SAFE and out.u_applied == ZERO_U and not out.reset_integrators
    state, out = step(CFG, state, SafetyInputs(6 * DT, operator=OperatorRequest.DISARM))
    assert out.arm_state is ArmState.DISARMED and kinds(out) == ["disarmed"]
    state, out = step(CFG, state, SafetyInputs(7 * DT, operator=OperatorRequest.ARM))
    assert out.arm_state is ArmState.ARMED and out.reset_integrators


def test_rearm_from_safe_needs_a_new_command():
    state = armed(0.0)
    state, _ = step(CFG, state, SafetyInputs(DT, operator=OperatorRequest.ESTOP))
    state, out = step(CFG, state, SafetyInputs(2 * DT, operator=OperatorRequest.ARM))
    assert out.arm_state is ArmState.ARMED and out.u_applied == ZERO_U  # the old command is not reused
    _, out = step(CFG, state, SafetyInputs(3 * DT, command=CommandIn(3 * DT, U)))
    assert out.u_applied == U


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="control_period_s"):
        SafetyConfig(control_period_s=0.0, q_min=(0, 0, 0), q_max=(1, 1, 1), pressure_max_Pa=1.0)
    with pytest.raises(ValueError, match="stale_periods"):
        SafetyConfig(control_period_s=DT, q_min=(0, 0, 0), q_max=(1, 1, 1), pressure_max_Pa=1.0, stale_periods=0)


def test_external_fault_goes_safe():
    _, out = step(CFG, armed(0.0), SafetyInputs(DT, fault="lockstep timeout: no command from controller"))
    assert out.arm_state is ArmState.SAFE and kinds(out) == ["lockstep_timeout", "safe_entered"]


@pytest.mark.parametrize("action,alive,expected,why", [
    ("arm", True, "arm", ""),
    ("arm", False, None, "no controller alive"),
    ("disarm", False, "disarm", ""),
    ("estop", False, "estop", ""),
    ("launch", True, None, "action 'launch': expected arm, disarm or estop"),
])
def test_operator_requests_are_accepted_or_refused_with_a_reason(action, alive, expected, why):
    from hil.safety.state_machine import accept_operator_request

    request, refusal = accept_operator_request(action, alive)
    assert (None if request is None else str(request)) == expected and refusal == why


def test_a_command_sent_before_the_arm_neither_moves_the_valves_nor_trips_the_rearm():
    """A backlog delivered after a link cut: its commands are older than the arm."""
    state, _ = step(CFG, INITIAL, SafetyInputs(4.0, operator=OperatorRequest.ARM))
    state, _ = step(CFG, state, SafetyInputs(4.0, command=CommandIn(4.0, U), joints=GOOD_Q, pressures_Pa=GOOD_P))
    state, out = step(CFG, state, SafetyInputs(4.5, joints=GOOD_Q, pressures_Pa=GOOD_P))
    assert out.arm_state is ArmState.SAFE  # the cut: stale
    state, out = step(CFG, state, SafetyInputs(4.515, operator=OperatorRequest.ARM,
                                              command=CommandIn(4.365, (0.5, 0.5, 0.5)),
                                              joints=GOOD_Q, pressures_Pa=GOOD_P))
    assert out.arm_state is ArmState.ARMED and out.u_applied == ZERO_U and kinds(out) == ["armed"]
    state, out = step(CFG, state, SafetyInputs(4.52, command=CommandIn(4.515, U), joints=GOOD_Q, pressures_Pa=GOOD_P))
    assert out.arm_state is ArmState.ARMED and out.u_applied == U


def test_a_malformed_arm_request_is_refused_with_why_and_queues_nothing():
    from hil.messages.heave_hil_pb2 import ArmReply
    from services.plant_adapter.arm_query import answer_arm_request

    queue: list = []
    reply = ArmReply.FromString(answer_arm_request(b"\x0a\xff\xff", True, ArmState.DISARMED, queue, "the next period"))
    assert not reply.accepted and reply.detail.startswith("not a heave_hil.ArmRequest") and queue == []


@pytest.mark.parametrize("ahead_periods, refused", [(0.0, False), (1.0, False), (1.01, True), (2000.0, True)])
def test_a_command_stamped_ahead_of_the_plant_is_refused(ahead_periods, refused):
    """A command carries the t of the measurement it answers: one stamped later than the plant's clock would
    hold the deadman off after its sender went silent, by as much as it is ahead."""
    state = armed(1.0)
    now = 1.0 + DT
    state, out = step(CFG, state, SafetyInputs(now, command=CommandIn(now + ahead_periods * DT, U),
                                               joints=GOOD_Q, pressures_Pa=GOOD_P))
    assert (out.arm_state is ArmState.SAFE) == refused
    if refused:
        assert kinds(out) == ["invalid_input", "safe_entered"] and "ahead of plant t" in out.events[0].detail
        assert out.u_applied == ZERO_U and state.rejected == 1


@settings(max_examples=200)
@given(stamps=st.lists(st.floats(-5.0, 50.0, allow_nan=False), min_size=1, max_size=20))
def test_whatever_the_stamps_the_deadman_trips_within_three_periods_of_the_last_command(stamps):
    """Commands with any stamps, one a period, then silence: the machine is SAFE within the deadman's three periods,
    plus the one period a stamp may lead, plus a step, of the last command's arrival."""
    state, now = armed(0.0), 0.0
    for t_c in stamps:
        now += DT
        state, out = step(CFG, state, SafetyInputs(now, command=CommandIn(t_c, U), joints=GOOD_Q, pressures_Pa=GOOD_P))
    last = now
    while now < last + 5 * DT - 1e-9:
        now += DT
        state, out = step(CFG, state, SafetyInputs(now, joints=GOOD_Q, pressures_Pa=GOOD_P))
    assert out.arm_state is ArmState.SAFE, (stamps, state)
