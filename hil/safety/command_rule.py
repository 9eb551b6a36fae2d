"""The per-period command rule: what the plant adapter does with the commands that arrived in one period.

Every backend (lockstep, real time, MAVLink) calls `decide_period` once per plant period with the
commands in arrival order. The rule:

* every refused command (undecodable, wrong shape, NaN, |u| > 1: `check_command`) gets a state-machine
  step of its own, in arrival order, so each is counted and named, and one while ARMED makes it SAFE;
* of the acceptable commands only the newest by its header t (then seq) is stepped: an older one that
  arrived in the same period is superseded, never applied (a link that delivers late delivers a backlog
  at once); a duplicate of it changes nothing;
* with no command at all, one step without (the deadman: a stale last command is a fault);
* the operator's request and a fault the adapter's shell saw go with the first step.

In lockstep the period's commands are the tick's own command and any undecodable one that came with
it; `hil sim` has no wire, so it only ever passes one valid command and takes the same path.
"""
from __future__ import annotations

from typing import NamedTuple, Sequence

from hil.safety.state_machine import (
    CommandIn,
    OperatorRequest,
    SafetyConfig,
    SafetyInputs,
    SafetyOutput,
    SafetyState,
    check_command,
    step,
)


class PeriodDecision(NamedTuple):
    state: SafetyState
    out: SafetyOutput  # the last step's valves and arm state; every step's events, in order
    applied: int  # index in `commands` of the command that was stepped as the period's command, -1: none
    refused: int  # how many of `commands` were refused


def decide_period(config: SafetyConfig, state: SafetyState, now_s: float, commands: Sequence[CommandIn], *,
                  operator: OperatorRequest | None = None, controller_alive: bool = True,
                  joints: tuple[float, float, float] | None = None, pressures_Pa: tuple[float, ...] | None = None,
                  fault: str = "") -> PeriodDecision:
    refused = [c for c in commands if check_command(config, c)]
    valid = [i for i, c in enumerate(commands) if not check_command(config, c)]
    # The newest by (header t, seq); two arrivals of one command are one, and of two different commands with the
    # same t and seq (nothing a single controller sends) the later arrival is the newer word.
    newest = max(valid, key=lambda i: (commands[i].t_s, commands[i].seq, i), default=-1)
    steps: list[CommandIn | None] = [*refused, *([commands[newest]] if newest >= 0 else [])] or [None]
    events = []
    reset = False
    out = None
    for n, command in enumerate(steps):
        first = n == 0
        state, out = step(config, state, SafetyInputs(
            now_s=now_s, command=command, operator=operator if first else None, controller_alive=controller_alive,
            joints=joints, pressures_Pa=pressures_Pa, fault=fault if first else ""))
        events.extend(out.events)
        reset = reset or out.reset_integrators
    return PeriodDecision(state, out._replace(reset_integrators=reset, events=tuple(events)), newest, len(refused))
