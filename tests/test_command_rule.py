"""The per-period command rule (hil.safety.command_rule), over random arrival orders (Hypothesis).

A model states what the period must come to without the state machine's steps: the newest acceptable
command (by header t) is the only one that can reach the valves, every refused one is counted, one
refused while ARMED is SAFE, a stale newest command is SAFE, and nothing leaves SAFE without an arm.
A command of another boot than the one the arm latched is refused, however fresh; the latch is per arm.
"""
from __future__ import annotations

import math

from hypothesis import assume, given, settings
from hypothesis import strategies as st

from test_adapter_safety import CFG, DT, GOOD_P, GOOD_Q  # the state machine's tests' limits and plant

from hil.safety.command_rule import decide_period
from hil.safety.state_machine import (
    INITIAL,
    ZERO_U,
    ArmState,
    CommandIn,
    OperatorRequest,
    SafetyInputs,
    check_command,
    step,
)

NOW = 1.0  # the period's plant time, s
GOOD = dict(joints=GOOD_Q, pressures_Pa=GOOD_P)
OWN = "5e551011c0de"  # the boot of the controller the adapter is armed with
OTHERS = ("c0ffee0b0075", "intruder", "")  # a restarted controller, a tool, a sender with no boot

spool = st.floats(-1.0, 1.0, allow_nan=False)
valid = st.builds(lambda age, u, seq: CommandIn(NOW - age, u, seq, boot=OWN),
                  st.floats(0.0, 6 * DT), st.tuples(spool, spool, spool), st.integers(0, 10_000))
refused = st.one_of(
    st.builds(lambda seq: CommandIn(math.nan, (), seq, "not a heave_hil.ValveCommand"), st.integers(0, 10_000)),
    st.builds(lambda u: CommandIn(NOW, u), st.tuples(st.floats(1.01, 1e6), spool, spool)),
    st.builds(lambda: CommandIn(NOW, (math.nan, 0.0, 0.0))),
    st.builds(lambda: CommandIn(NOW, (0.1, 0.2))),
)
# Well formed and fresh (up to 6 periods old or ahead: newer than any of the controller's), of another boot.
foreign = st.builds(lambda age, u, seq, boot: CommandIn(NOW - age, u, seq, boot=boot),
                    st.floats(-6 * DT, 6 * DT), st.tuples(spool, spool, spool), st.integers(0, 10_000),
                    st.sampled_from(OTHERS))
period = st.lists(st.one_of(valid, refused, foreign), max_size=8)


def armed_state():
    """ARMED, with a fresh command of OWN applied just before this period (at NOW - DT): OWN is latched."""
    state, _ = step(CFG, INITIAL, SafetyInputs(NOW - 2 * DT, operator=OperatorRequest.ARM))
    state, out = step(CFG, state, SafetyInputs(NOW - DT, command=CommandIn(NOW - DT, (0.05, 0.05, 0.05), boot=OWN),
                                               **GOOD))
    assert out.arm_state is ArmState.ARMED and state.controller_boot == OWN
    return state


def model(state, commands):
    """(arm state, u on the valves, refused count) the period must end with, from ARMED with OWN latched."""
    bad = sum(1 for c in commands if check_command(CFG, c) or c.boot != OWN)
    good = [c for c in commands if not check_command(CFG, c) and c.boot == OWN]
    if bad:
        return ArmState.SAFE, ZERO_U, bad
    last_t, last_u = state.command_t_s, state.command_u
    if good:
        newest = max(reversed(good), key=lambda c: (c.t_s, c.seq))  # of equal (t, seq): the later arrival
        if newest.t_s >= state.armed_at_s - 1e-9:  # one sent before the arm (a backlog) is no command after it
            last_t, last_u = newest.t_s, tuple(float(v) for v in newest.u)
    if NOW - last_t > CFG.stale_after_s + 1e-12:
        return ArmState.SAFE, ZERO_U, 0
    return ArmState.ARMED, last_u, 0


@settings(max_examples=300, deadline=None)
@given(period)
def test_an_armed_period_ends_as_the_model_says(commands):
    state = armed_state()
    d = decide_period(CFG, state, NOW, commands, **GOOD)
    arm, u, bad = model(state, commands)
    assert (d.out.arm_state, d.out.u_applied, d.refused) == (arm, u, bad)
    assert d.state.rejected == state.rejected + bad
    assert [e.kind for e in d.out.events].count("invalid_input") == bad  # each refusal named
    assert d.out.load_holding_open == (arm is ArmState.ARMED)


@settings(max_examples=200, deadline=None)
@given(period, st.randoms(use_true_random=False))
def test_the_arrival_order_changes_nothing_but_the_order_of_the_events(commands, rnd):
    valid = [c for c in commands if not check_command(CFG, c)]
    # Equal t and seq with other spools is no single controller's stream: arrival order breaks that tie.
    assume(len({(c.t_s, c.seq) for c in valid}) == len({(c.t_s, c.seq, c.u) for c in valid}))
    state = armed_state()
    shuffled = list(commands)
    rnd.shuffle(shuffled)
    a, b = decide_period(CFG, state, NOW, commands, **GOOD), decide_period(CFG, state, NOW, shuffled, **GOOD)
    assert (a.out.arm_state, a.out.u_applied, a.refused, a.state.rejected) == \
        (b.out.arm_state, b.out.u_applied, b.refused, b.state.rejected)
    assert sorted(e.kind for e in a.out.events) == sorted(e.kind for e in b.out.events)


@settings(max_examples=200, deadline=None)
@given(st.lists(valid, min_size=1, max_size=5))
def test_a_duplicated_command_is_one_command(commands):
    state = armed_state()
    once = decide_period(CFG, state, NOW, commands, **GOOD)
    twice = decide_period(CFG, state, NOW, [*commands, *commands], **GOOD)
    assert (twice.out.arm_state, twice.out.u_applied, twice.state) == (once.out.arm_state, once.out.u_applied,
                                                                        once.state)
    assert commands[twice.applied % len(commands)] == commands[once.applied]


@settings(max_examples=200, deadline=None)
@given(st.lists(period, min_size=1, max_size=6))
def test_nothing_leaves_safe_without_an_operator_arm(periods):
    state, _ = step(CFG, armed_state(), SafetyInputs(NOW, operator=OperatorRequest.ESTOP, **GOOD))
    assert state.arm is ArmState.SAFE
    for i, commands in enumerate(periods):
        d = decide_period(CFG, state, NOW + (i + 1) * DT, commands, **GOOD)
        assert d.out.arm_state is ArmState.SAFE and d.out.u_applied == ZERO_U and not d.out.load_holding_open
        state = d.state


def test_the_operator_and_the_shells_fault_go_with_the_first_step_only():
    state = armed_state()
    cmds = [CommandIn(NOW, (0.1, 0.2)), CommandIn(NOW, (0.2, 0.2, 0.2))]
    d = decide_period(CFG, state, NOW, cmds, operator=OperatorRequest.DISARM, fault="", **GOOD)
    assert d.out.arm_state is ArmState.DISARMED and [e.kind for e in d.out.events] == ["disarmed", "invalid_input"]
    d = decide_period(CFG, state, NOW, [], fault="lockstep timeout: no controller/command", **GOOD)
    assert d.out.arm_state is ArmState.SAFE and d.applied == -1 and d.refused == 0
    assert [e.kind for e in d.out.events] == ["lockstep_timeout", "safe_entered"]


def test_an_arm_in_a_period_with_a_refused_command_still_resets_the_integrators():
    state, _ = step(CFG, INITIAL, SafetyInputs(0.0))
    d = decide_period(CFG, state, NOW, [CommandIn(NOW, ()), CommandIn(NOW, ())], operator=OperatorRequest.ARM, **GOOD)
    assert d.out.reset_integrators  # the first step's arm said so; the second refusal's step must not hide it
    assert d.out.arm_state is ArmState.SAFE and d.refused == 2


# -- the controller's boot: latched by the first command an arm takes, refused from any other sender ------------
@settings(max_examples=300, deadline=None)
@given(st.lists(st.one_of(valid, refused), max_size=4), st.lists(foreign, min_size=1, max_size=4),
       st.randoms(use_true_random=False))
def test_a_command_of_another_boot_is_never_applied(own, others, rnd):
    commands = [*own, *others]
    rnd.shuffle(commands)
    d = decide_period(CFG, armed_state(), NOW, commands, **GOOD)
    assert d.out.arm_state is ArmState.SAFE and d.out.u_applied == ZERO_U and not d.out.load_holding_open
    assert d.refused == len(others) + sum(1 for c in own if check_command(CFG, c))
    assert d.applied < 0 or commands[d.applied].boot == OWN
    named = [e.detail for e in d.out.events if e.kind == "invalid_input" and "not the armed controller's" in e.detail]
    assert len(named) == len(others) and all(repr(OWN) in detail for detail in named)  # both boots named


requests = st.sampled_from([None, None, OperatorRequest.ARM, OperatorRequest.DISARM])


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.sampled_from((OWN, *OTHERS)), requests), min_size=1, max_size=16))
def test_the_latch_is_per_arm(periods):
    """One fresh command a period, from one of four boots, and an operator request now and then: while ARMED
    only the boot of the first command after the latest arm reaches the valves; another boot's is refused (SAFE)."""
    state = INITIAL
    arm, latched = ArmState.DISARMED, None  # the model
    for k, (boot, op) in enumerate(periods):
        t = (k + 1) * DT
        u = (0.01 * (k + 1), 0.0, 0.0)
        d = decide_period(CFG, state, t, [CommandIn(t, u, k, boot=boot)], operator=op, **GOOD)
        state = d.state
        if op is OperatorRequest.ARM and arm is not ArmState.ARMED:
            arm, latched = ArmState.ARMED, None
        elif op is OperatorRequest.DISARM:
            arm, latched = ArmState.DISARMED, None
        refused = arm is ArmState.ARMED and latched is not None and boot != latched
        if arm is ArmState.ARMED:
            arm, latched = (ArmState.SAFE, None) if refused else (arm, boot if latched is None else latched)
        assert (d.out.arm_state, d.refused, state.controller_boot) == (arm, int(refused), latched)
        assert d.out.u_applied == (u if arm is ArmState.ARMED else ZERO_U)


def test_two_boots_before_any_is_latched_are_both_refused():
    """ARMED, no command taken yet: of two senders neither can be told to be the armed controller."""
    state, _ = step(CFG, INITIAL, SafetyInputs(NOW - DT, operator=OperatorRequest.ARM))
    assert state.controller_boot is None
    a, b = CommandIn(NOW, (0.1, 0.1, 0.1), 7, boot=OWN), CommandIn(NOW, (0.7771,) * 3, 9, boot="c0ffee0b0075")
    d = decide_period(CFG, state, NOW, [a, b], **GOOD)
    assert d.out.arm_state is ArmState.SAFE and d.out.u_applied == ZERO_U and d.refused == 2 and d.applied == -1
    assert d.state.controller_boot is None
    assert all("2 boots" in e.detail for e in d.out.events if e.kind == "invalid_input")


def test_a_backlog_from_before_the_arm_latches_nothing():
    state, _ = step(CFG, INITIAL, SafetyInputs(NOW, operator=OperatorRequest.ARM))
    d = decide_period(CFG, state, NOW + DT, [CommandIn(NOW - DT, (0.3, 0.3, 0.3), boot="c0ffee0b0075")], **GOOD)
    assert d.out.arm_state is ArmState.ARMED and d.out.u_applied == ZERO_U and d.state.controller_boot is None
    d = decide_period(CFG, d.state, NOW + 2 * DT, [CommandIn(NOW + 2 * DT, (0.2, 0.2, 0.2), boot=OWN)], **GOOD)
    assert d.out.u_applied == (0.2, 0.2, 0.2) and d.state.controller_boot == OWN


def test_an_arm_and_the_first_command_in_one_period_latch_it():
    d = decide_period(CFG, INITIAL, NOW, [CommandIn(NOW, (0.2, 0.2, 0.2), boot=OWN)], operator=OperatorRequest.ARM,
                      **GOOD)
    assert d.out.arm_state is ArmState.ARMED and d.state.controller_boot == OWN and d.out.u_applied == (0.2, 0.2, 0.2)


def test_leaving_armed_forgets_the_controller():
    """Disarmed or SAFE nothing is applied, whoever sends: a restarted controller is not refused (nor counted) then."""
    restarted = "c0ffee0b0075"
    d = decide_period(CFG, armed_state(), NOW, [CommandIn(NOW, (0.1, 0.1, 0.1), boot=restarted)],
                      operator=OperatorRequest.DISARM, **GOOD)
    assert d.out.arm_state is ArmState.DISARMED and d.refused == 0 and d.state.controller_boot is None
    d = decide_period(CFG, d.state, NOW + DT, [CommandIn(NOW + DT, (0.1, 0.1, 0.1), boot=restarted)],
                      operator=OperatorRequest.ARM, **GOOD)
    d = decide_period(CFG, d.state, NOW + 2 * DT, [CommandIn(NOW + 2 * DT, (0.2, 0.2, 0.2), boot=restarted)], **GOOD)
    assert d.out.arm_state is ArmState.ARMED and d.out.u_applied == (0.2, 0.2, 0.2)
    assert d.state.controller_boot == restarted
    d = decide_period(CFG, d.state, NOW + 3 * DT, [CommandIn(NOW + 3 * DT, (0.2, 0.2, 0.2), boot=OWN)], **GOOD)
    assert d.out.arm_state is ArmState.SAFE and d.refused == 1  # the old controller's boot is now the other one


def test_a_huge_boot_is_named_cut_short():
    d = decide_period(CFG, armed_state(), NOW, [CommandIn(NOW, (0.1, 0.1, 0.1), boot="x" * 1_000_000)], **GOOD)
    (refusal,) = [e.detail for e in d.out.events if e.kind == "invalid_input"]
    assert len(refusal) < 200 and repr(OWN) in refusal
