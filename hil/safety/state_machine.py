"""The plant adapter's arm state machine, as a pure step (no Zenoh, no clock).

    step(config, state, inputs) -> (state, SafetyOutput)      once per plant (control) period

DISARMED --arm--> ARMED --any fault--> SAFE --disarm--> DISARMED;  SAFE --arm--> ARMED.

Valves move only while ARMED: `u_applied` is the last accepted command while ARMED and zero
otherwise, and the load-holding valves are open only while ARMED. A fault while ARMED makes
the machine SAFE in the same period it is seen: a stale command (its `t` older than
`stale_periods` control periods by the plant's clock; no command at all within
`first_command_periods` after arming, a longer allowance because a controller's first answer
after an arm pays one-off costs (first publish on a route, cold code paths) that a 3-period
deadman would turn into a spurious SAFE), a rejected command (wrong schema, NaN, |u| > 1), a joint or pressure
limit, the controller's liveliness gone, or an e-stop. Nothing leaves SAFE but an operator
arm, which also tells the controller to reset its integrators (`reset_integrators`).
A rejected command is counted and never applied, whatever the state.

Commands are taken from one controller per arm: the first command accepted while ARMED latches its
header boot (`controller_boot`), and while ARMED a command of any other boot is rejected (counted,
named, SAFE). Leaving ARMED forgets it (nothing is applied then, whoever sends), and the next arm
latches anew: a restarted controller has a new boot, and its liveliness loss made the machine SAFE,
so it needs an operator's arm anyway.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import NamedTuple, Sequence

ZERO_U = (0.0, 0.0, 0.0)


class ArmState(enum.StrEnum):
    DISARMED = "DISARMED"
    ARMED = "ARMED"
    SAFE = "SAFE"


class OperatorRequest(enum.StrEnum):
    ARM = "arm"
    DISARM = "disarm"
    ESTOP = "estop"


def accept_operator_request(action: str, controller_alive: bool) -> tuple[OperatorRequest | None, str]:
    """The request to queue, or None and why it is refused (arm needs a live controller)."""
    try:
        request = OperatorRequest(action)
    except ValueError:
        return None, f"action {action!r}: expected arm, disarm or estop"
    if request is OperatorRequest.ARM and not controller_alive:
        return None, "no controller alive"
    return request, ""


@dataclass(frozen=True)
class SafetyConfig:
    control_period_s: float  # the controller's period, s (the staleness unit)
    q_min: tuple[float, float, float]  # joint limits: q1, q2 rad; q3 m
    q_max: tuple[float, float, float]
    pressure_max_Pa: float  # any piston-side pressure above this is a limit (relief level)
    stale_periods: int = 3  # a command older than this many control periods is stale
    first_command_periods: int = 40  # after an arm, the first command may take this long (200 ms at 200 Hz)
    joint_margin: float = 0.005  # rad or m beyond q_min/q_max before it counts as a limit
    u_tolerance: float = 1e-9  # |u| up to 1 + this is in range (the controller scales to exactly 1)

    def __post_init__(self) -> None:
        if not self.control_period_s > 0:
            raise ValueError(f"control_period_s {self.control_period_s!r}: expected > 0")
        if self.stale_periods < 1:
            raise ValueError(f"stale_periods {self.stale_periods!r}: expected at least 1")

    @property
    def stale_after_s(self) -> float:
        return self.stale_periods * self.control_period_s

    @property
    def first_command_periods_effective(self) -> int:
        return max(self.first_command_periods, self.stale_periods)  # never shorter than the deadman

    @property
    def first_command_within_s(self) -> float:
        return self.first_command_periods_effective * self.control_period_s


class CommandIn(NamedTuple):
    """A command as the adapter decoded it; `schema_error` non-empty if it could not be."""

    t_s: float  # header.t of the command, s
    u: tuple[float, ...]  # the spools as sent (any length: checked here)
    seq: int = 0
    schema_error: str = ""
    boot: str = ""  # header.boot of its sender (hil sim and the unit tests: "", one controller throughout)


class SafetyInputs(NamedTuple):
    now_s: float  # the plant's clock (session time), s
    command: CommandIn | None = None  # a command that arrived this period, if any
    operator: OperatorRequest | None = None
    controller_alive: bool = True
    joints: tuple[float, float, float] | None = None  # measured q1, q2 rad, q3 m
    pressures_Pa: tuple[float, ...] | None = None  # measured piston-side pressures
    fault: str = ""  # a fault the adapter's shell saw itself (e.g. a lockstep timeout), with why
    refusal: str = ""  # why the period's rule refuses `command` beyond what this step checks (hil.safety.command_rule)


class SafetyEvent(NamedTuple):
    kind: str  # a hil.messages.EventKind value
    detail: str  # why, with the numbers


@dataclass(frozen=True)
class SafetyState:
    arm: ArmState = ArmState.DISARMED
    command_t_s: float | None = None  # t of the last accepted command
    command_u: tuple[float, float, float] = ZERO_U
    armed_at_s: float | None = None  # when the last arm happened (staleness before any command)
    rejected: int = 0  # commands refused (cumulative)
    safe_reason: str = ""  # why the machine last went SAFE
    controller_boot: str | None = None  # ARMED: the boot it takes commands from (None: the next accepted one latches)


class SafetyOutput(NamedTuple):
    u_applied: tuple[float, float, float]
    load_holding_open: bool
    arm_state: ArmState
    reset_integrators: bool  # an arm happened this period: the controller must reset PID and integral of i_ss
    events: tuple[SafetyEvent, ...]


INITIAL = SafetyState()


def check_command(config: SafetyConfig, cmd: CommandIn) -> str:
    """Why `cmd` must be refused ("" if it is acceptable)."""
    if cmd.schema_error:
        return f"wrong schema: {cmd.schema_error}"
    if len(cmd.u) != 3:
        return f"wrong schema: u has {len(cmd.u)} elements, expected 3"
    if not math.isfinite(cmd.t_s):
        return f"non-finite header t {cmd.t_s!r}"
    for i, value in enumerate(cmd.u):
        if not math.isfinite(value):
            return f"u[{i}] = {value!r} is not finite"
        if abs(value) > 1.0 + config.u_tolerance:
            return f"u[{i}] = {value:.6g} is outside [-1, 1]"
    return ""


def check_not_ahead(config: SafetyConfig, cmd: CommandIn, now_s: float) -> str:
    """Why `cmd` is refused for its stamp ("" if not ahead). A command answers a measurement and carries its t, so
    it is never ahead of the plant's clock; one stamped later would keep the deadman satisfied after its sender
    went silent (by as much as it is ahead), so more than a period ahead is refused."""
    ahead_s = cmd.t_s - now_s
    if ahead_s > config.control_period_s + 1e-9:
        return (f"header t = {cmd.t_s:.4f} s is {ahead_s:.4f} s ahead of plant t = {now_s:.4f} s (more than one "
                "period: a command carries the t of the measurement it answers)")
    return ""


def arms(state: SafetyState, operator: OperatorRequest | None, controller_alive: bool) -> bool:
    """Whether this operator request arms the machine (and so clears the controller latch)."""
    return operator is OperatorRequest.ARM and controller_alive and state.arm is not ArmState.ARMED


def latch_after_request(state: SafetyState, operator: OperatorRequest | None, controller_alive: bool) -> str | None:
    """The boot a period's commands are judged by once its operator request is applied (an arm or a disarm
    forgets the controller)."""
    if arms(state, operator, controller_alive) or operator is OperatorRequest.DISARM:
        return None
    return state.controller_boot


def check_sender(controller_boot: str | None, cmd: CommandIn) -> str:
    """Why `cmd` must be refused for its sender ("" if no boot is latched yet, or it is the latched one)."""
    if controller_boot is None or cmd.boot == controller_boot:
        return ""
    return f"from boot {boot_text(cmd.boot)}, not the armed controller's {boot_text(controller_boot)}"


def boot_text(boot: str, limit: int = 32) -> str:
    """A boot as an event names it: quoted, and cut short (a hostile header may carry a megabyte of one)."""
    return repr(boot if len(boot) <= limit else boot[:limit] + "...")


def check_limits(config: SafetyConfig, joints: Sequence[float] | None, pressures: Sequence[float] | None) -> str:
    """Why the measured plant is at a limit ("" if it is not)."""
    names = ("q1", "q2", "q3")
    units = ("rad", "rad", "m")
    if joints is not None:
        for i, value in enumerate(joints):
            lo, hi = config.q_min[i] - config.joint_margin, config.q_max[i] + config.joint_margin
            if not lo <= value <= hi:  # NaN fails this too
                return (f"{names[i]} = {value:.6g} {units[i]} outside [{config.q_min[i]:.6g}, {config.q_max[i]:.6g}]"
                        f" (margin {config.joint_margin:g})")
    if pressures is not None:
        for i, value in enumerate(pressures):
            if not value <= config.pressure_max_Pa:
                return f"piston pressure {i + 1} = {value / 1e5:.2f} bar above {config.pressure_max_Pa / 1e5:.2f} bar"
    return ""


def step(config: SafetyConfig, state: SafetyState, inp: SafetyInputs) -> tuple[SafetyState, SafetyOutput]:
    events: list[SafetyEvent] = []
    arm = state.arm
    command_t, command_u, armed_at = state.command_t_s, state.command_u, state.armed_at_s
    rejected, reason = state.rejected, state.safe_reason
    reset = False
    fault: tuple[str, str] | None = None  # (kind, detail) of the first fault seen while ARMED

    op = inp.operator
    if op is OperatorRequest.ESTOP:
        events.append(SafetyEvent("estop", f"operator e-stop at t = {inp.now_s:.4f} s"))
        if arm is ArmState.ARMED:
            fault = ("estop", "operator e-stop")
        elif arm is ArmState.DISARMED:
            arm, reason = ArmState.SAFE, "operator e-stop"
            events.append(SafetyEvent("safe_entered", "operator e-stop while disarmed"))
    elif op is OperatorRequest.DISARM:
        if arm is not ArmState.DISARMED:
            events.append(SafetyEvent("disarmed", f"operator disarm from {arm} at t = {inp.now_s:.4f} s"))
            arm = ArmState.DISARMED
    elif op is OperatorRequest.ARM:
        if not inp.controller_alive:
            events.append(SafetyEvent("info", f"arm refused at t = {inp.now_s:.4f} s: no controller alive"))
        elif arms(state, op, inp.controller_alive):
            events.append(SafetyEvent("armed", f"operator arm from {arm} at t = {inp.now_s:.4f} s; "
                                               "controller integrators reset"))
            arm, armed_at, reset = ArmState.ARMED, inp.now_s, True
            command_t, command_u = None, ZERO_U  # only a command sent after the arm (t >= armed_at) counts
    latch = latch_after_request(state, op, inp.controller_alive)  # an arm or a disarm forgets the controller

    if inp.command is not None:
        why = (check_command(config, inp.command) or inp.refusal or check_sender(latch, inp.command)
               or check_not_ahead(config, inp.command, inp.now_s))  # who sent it is said before when
        if why:
            rejected += 1
            detail = f"command seq {inp.command.seq} refused ({rejected} so far): {why}"
            events.append(SafetyEvent("invalid_input", detail))
            if arm is ArmState.ARMED and fault is None:
                fault = ("invalid_input", detail)
        elif arm is ArmState.ARMED and armed_at is not None and inp.command.t_s < armed_at - 1e-9:
            pass  # sent before the arm (a backlog after a link cut): not a command after the arm, ignored
        else:
            command_t = inp.command.t_s
            command_u = (float(inp.command.u[0]), float(inp.command.u[1]), float(inp.command.u[2]))
            if arm is ArmState.ARMED and latch is None:  # the first command this arm takes names its controller
                latch = inp.command.boot

    if inp.fault and arm is ArmState.ARMED and fault is None:
        fault = ("lockstep_timeout" if "lockstep" in inp.fault else "info", inp.fault)
    if arm is ArmState.ARMED and fault is None:
        if not inp.controller_alive:
            fault = ("liveliness_lost", f"controller liveliness lost at t = {inp.now_s:.4f} s")
    if arm is ArmState.ARMED and fault is None:
        why = check_limits(config, inp.joints, inp.pressures_Pa)
        if why:
            fault = ("limit", why)
    if arm is ArmState.ARMED and fault is None:
        limit = config.stale_after_s
        if command_t is None:
            waited = inp.now_s - (armed_at if armed_at is not None else inp.now_s)
            first = config.first_command_within_s
            if waited > first + 1e-12:
                fault = ("stale_command", f"no command {waited:.4f} s after arming at plant t = {inp.now_s:.4f} s "
                                          f"(> {config.first_command_periods_effective} periods = {first:.4f} s)")
        else:
            age = inp.now_s - command_t
            if age > limit + 1e-12:
                fault = ("stale_command", f"command t = {command_t:.4f} s is {age:.4f} s old at plant t = "
                                          f"{inp.now_s:.4f} s (> {config.stale_periods} periods = {limit:.4f} s)")

    if fault is not None:
        kind, detail = fault
        if kind != "estop" and kind != "invalid_input":
            events.append(SafetyEvent(kind, detail))
        arm, reason = ArmState.SAFE, detail
        events.append(SafetyEvent("safe_entered", f"{kind}: {detail}; valves neutral, load-holding valves closed"))

    armed = arm is ArmState.ARMED
    new_state = SafetyState(arm, command_t, command_u, armed_at, rejected, reason, latch if armed else None)
    out = SafetyOutput(command_u if armed else ZERO_U, armed, arm, reset, tuple(events))
    return new_state, out


def config_for(setup) -> SafetyConfig:
    """The adapter's limits for a session: the rig's joint limits, 1.25 x supply as the relief level."""
    g = setup.rig.geometry
    return SafetyConfig(
        control_period_s=setup.control_dt_s,
        q_min=tuple(g.q_min),
        q_max=tuple(g.q_max),
        pressure_max_Pa=1.25 * setup.rig.hydraulics.supply_pressure_Pa,
    )


__all__ = [
    "ArmState", "OperatorRequest", "SafetyConfig", "CommandIn", "SafetyInputs", "SafetyEvent", "SafetyState",
    "SafetyOutput", "INITIAL", "ZERO_U", "arms", "boot_text", "check_command", "check_not_ahead", "check_sender", "check_limits",
    "latch_after_request", "step", "config_for",
]
