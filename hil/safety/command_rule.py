"""The per-period command rule: what the plant adapter does with the commands that arrived in one period.

Every backend (lockstep, real time, MAVLink) calls `decide_period` once per plant period with the
commands in arrival order. The rule:

* every refused command (undecodable, wrong shape, NaN, |u| > 1: `check_command`; of another boot than
  the controller this arm latched: `check_sender`) gets a state-machine step of its own, in arrival
  order, so each is counted and named, and one while ARMED makes it SAFE;
* while ARMED with no boot latched yet, acceptable commands of two or more boots in one period are all
  refused: which of them is the armed controller cannot be told (the one stepped would latch its boot);
* of the acceptable commands only the newest by its header t (then seq) is stepped: an older one that
  arrived in the same period is superseded, never applied (a link that delivers late delivers a backlog
  at once); a duplicate of it changes nothing;
* with no command at all, one step without (the deadman: a stale last command is a fault);
* the operator's request and a fault the adapter's shell saw go with the first step.

In lockstep the period's commands are the tick's own command and any other that came with it
(undecodable, or a second one for a tick); `hil sim` has no wire and no state machine: it applies its one
controller's command every period, which is what this rule does with one valid command of one boot.
"""
from __future__ import annotations

from typing import NamedTuple, Sequence

from hil.safety.state_machine import (
    ArmState,
    CommandIn,
    OperatorRequest,
    SafetyConfig,
    SafetyInputs,
    SafetyOutput,
    SafetyState,
    arms,
    boot_text,
    check_command,
    check_sender,
    latch_after_request,
    step,
)


class PeriodDecision(NamedTuple):
    state: SafetyState
    out: SafetyOutput  # the last step's valves and arm state; every step's events, in order
    applied: int  # index in `commands` of the command that was stepped as the period's command, -1: none
    refused: int  # how many of `commands` were refused
    refused_at: tuple[int, ...] = ()  # their indices in `commands`, in arrival order


def decide_period(config: SafetyConfig, state: SafetyState, now_s: float, commands: Sequence[CommandIn], *,
                  operator: OperatorRequest | None = None, controller_alive: bool = True,
                  joints: tuple[float, float, float] | None = None, pressures_Pa: tuple[float, ...] | None = None,
                  fault: str = "") -> PeriodDecision:
    armed_by_request = arms(state, operator, controller_alive)
    latch = latch_after_request(state, operator, controller_alive)  # the boot this period's commands must come from
    why = [check_command(config, c) or check_sender(latch, c) for c in commands]
    boots = sorted({c.boot for c, w in zip(commands, why) if not w})
    if latch is None and len(boots) > 1 and (armed_by_request or state.arm is ArmState.ARMED):
        named = ", ".join(map(boot_text, boots[:3])) + (", ..." if len(boots) > 3 else "")
        several = (f"commands of {len(boots)} boots ({named}) in one period before any was taken since the arm: "
                   "which is the armed controller's cannot be told")
        why = [w or several for w in why]
    refused = [i for i, w in enumerate(why) if w]
    valid = [i for i, w in enumerate(why) if not w]
    # The newest by (header t, seq); two arrivals of one command are one, and of two different commands with the
    # same t and seq (nothing a single controller sends) the later arrival is the newer word.
    newest = max(valid, key=lambda i: (commands[i].t_s, commands[i].seq, i), default=-1)
    steps: list[int | None] = [*refused, *([newest] if newest >= 0 else [])] or [None]
    events = []
    reset = False
    out = None
    for n, i in enumerate(steps):
        first = n == 0
        state, out = step(config, state, SafetyInputs(
            now_s=now_s, command=None if i is None else commands[i], operator=operator if first else None,
            controller_alive=controller_alive, joints=joints, pressures_Pa=pressures_Pa, fault=fault if first else "",
            refusal="" if i is None else why[i]))
        events.extend(out.events)
        reset = reset or out.reset_integrators
    return PeriodDecision(state, out._replace(reset_integrators=reset, events=tuple(events)), newest, len(refused),
                          tuple(refused))
