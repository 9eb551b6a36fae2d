"""A scenario's timed events as the session's processes (and `hil sim`) apply them; pure, no transport.

Motion switches (inject, stop) are composed into the session's motion before anything moves
(``compose_motion``: each checked against the envelope from its tick to the end). Setpoints,
kills and faults happen at the first control tick k with k dt >= at_s (``event_tick``), so a
lockstep run and `hil sim` do the same thing at the same tick whatever the wall clock does.
Faults themselves live in ``hil.plant.faults``.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import crane_controller as cc
import platform_motion as pm
from crane_controller.trajectory import MinimumJerkMove
from hil.config import ConfigError, to_plain
from hil.scenario.profile_files import load_mcap_record, load_profile_file
from hil.scenario.schema import PROCESS_ONLY_EVENTS, EventSpec, LoadedScenario
from platform_motion.profile_spec import ProfileSpec, build_profile
from platform_motion.schedule import (
    MotionSchedule,
    SwitchRefused,
    plan_switch,
    tick_at_or_after,
)

SETPOINT_SPEED_MPS = 0.1  # a setpoint move without a duration runs at about this mean speed (at least 1 s)
STOP_FADE_S = 5.0  # a stop without fade_s ramps to neutral over this long


def event_tick(ev: EventSpec, dt_s: float) -> int:
    """The control tick an event happens at."""
    return tick_at_or_after(ev.at_s, dt_s)


def spec_name(spec: ProfileSpec, source: str = "") -> str:
    """What platform/state's ``profile`` field says while a spec plays (short, human)."""
    name = Path(source).name
    return f"{spec.kind}:{name[:-5] if name.endswith('.toml') else name}" if source else spec.kind


def spec_json(spec: ProfileSpec) -> str:
    return json.dumps(to_plain(spec), sort_keys=True)


def load_inject_spec(ev: EventSpec, loaded: LoadedScenario) -> tuple[ProfileSpec, Path, str]:
    """The spec of an inject event, the directory its relative files start from, and its source name."""
    here = Path(loaded.source).resolve().parent
    if ev.spec is not None:
        return ev.spec, here, ""
    local = here / ev.profile
    spec, base_dir = load_profile_file(str(local) if local.exists() else ev.profile)
    return spec, base_dir, ev.profile


def compose_motion(loaded: LoadedScenario, base: pm.HeaveProfile, base_name: str, geometry: pm.StewartGeometry,
                   envelope: pm.Envelope, dt_s: float) -> MotionSchedule:
    """The base profile with the scenario's inject and stop events, each checked from its tick to the end.

    A refusal is a ConfigError naming the event (and, beyond the envelope, the first violating
    tick, DOF, limit and excess).
    """
    sc = loaded.scenario
    schedule = MotionSchedule(base, base_name)
    order = sorted((ev.at_s, i) for i, ev in enumerate(sc.events) if ev.kind in ("inject", "stop"))
    for _at, i in order:
        ev = sc.events[i]
        where = f"events[{i}]"
        if ev.kind == "inject":
            spec, base_dir, source = load_inject_spec(ev, loaded)
            profile, name = build_profile(spec, base_dir=base_dir, mcap_loader=load_mcap_record), spec_name(spec, source)
            fade_s = ev.fade_s or spec.ramp_s
        else:
            profile, name, fade_s = None, "neutral", ev.fade_s or STOP_FADE_S
        try:
            schedule = plan_switch(schedule, profile, name=name, at_s=ev.at_s, fade_s=fade_s, earliest_s=0.0,
                                   dt_s=dt_s, end_s=sc.duration_s, envelope=envelope, geometry=geometry)
        except (SwitchRefused, pm.EnvelopeError) as exc:
            raise ConfigError(loaded.source, where, f"{ev.kind} at t = {ev.at_s} s refused: {exc}") from None
    return schedule


def setpoint_ticks(loaded: LoadedScenario, dt_s: float) -> dict[int, EventSpec]:
    """Setpoint events by the tick they happen at."""
    return {event_tick(ev, dt_s): ev for ev in loaded.scenario.events if ev.kind == "setpoint"}


def apply_setpoint(state: cc.ControllerState, t_s: float, target_m: tuple[float, float],
                   duration_s: float) -> tuple[cc.ControllerState, MinimumJerkMove]:
    """A minimum-jerk move from the current reference to a global target (duration 0: ~0.1 m/s, >= 1 s)."""
    start = state.move.at(t_s).position_m
    if duration_s <= 0.0:
        duration_s = max(1.0, math.hypot(target_m[0] - start[0], target_m[1] - start[1]) / SETPOINT_SPEED_MPS)
    move = MinimumJerkMove(start, (float(target_m[0]), float(target_m[1])), t_s, duration_s)
    return cc.set_move(state, move), move


def kill_tick(loaded: LoadedScenario, service: str, dt_s: float) -> int | None:
    """The tick a kill event ends `service` at, or None."""
    ticks = [event_tick(ev, dt_s) for ev in loaded.scenario.events if ev.kind == "kill" and ev.service == service]
    return min(ticks) if ticks else None


def process_only_events(loaded: LoadedScenario) -> list[str]:
    """Events `hil sim` cannot play (no transport, no adapter processes), as 'events[i] (kind)'."""
    return [f"events[{i}] ({ev.kind})" for i, ev in enumerate(loaded.scenario.events) if ev.kind in PROCESS_ONLY_EVENTS]


def split_planned_kills(loaded: LoadedScenario, failures: list[str], ticks_done: int,
                        dt_s: float) -> tuple[list[str], list[str]]:
    """(failures, expected): what a kill event caused is expected, once the service did die by SIGKILL at
    or after its tick (its exit, the adapter's abort naming it, the other services' alarms about it)."""
    killed = {ev.service: event_tick(ev, dt_s) for ev in loaded.scenario.events if ev.kind == "kill"}
    died = {svc for svc, tick in killed.items()
            if ticks_done >= tick and any(f.startswith(f"{svc} exited with -9") for f in failures)}

    def planned(failure: str) -> bool:
        for svc in died:
            if failure.startswith(f"{svc} exited with "):
                return failure.startswith(f"{svc} exited with -9")
            if f"{svc} " in failure or f"{svc}:" in failure:
                return True
        return False

    expected = [f for f in failures if planned(f)]
    return [f for f in failures if not planned(f)], expected
