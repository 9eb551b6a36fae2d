"""A session's platform motion: a base profile and timed switches (injections, stops), all pure.

Session time is profile time of the base profile. A switch at ``at_s`` cross-fades from the
motion so far into the new profile (started at ``at_s``) over ``fade_s`` (``crossfade.CrossFade``:
no step in position, rate or acceleration), or, for a stop, into rest at neutral. Switches come
in increasing time; ``plan_switch`` validates a new one against the envelope from its start to the
session's end before anything moves. The runtime that receives injections is elsewhere
(services.platform_generator); ``hil.scenario.build`` composes a scenario's [[events]] the same way.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from platform_motion.crossfade import CrossFade
from platform_motion.envelope import (
    Envelope,
    EnvelopeError,
    EnvelopeViolation,
    check_series,
)
from platform_motion.profiles import HeaveProfile, NeutralHeave, pose_sample_of
from platform_motion.stewart import StewartGeometry

STOP_NAME = "neutral"
TICK_EPS = 1e-9  # a time within this many ticks of a tick is that tick (floating-point noise)


class SwitchRefused(ValueError):
    """A switch that cannot be scheduled (in the past, after the end, out of order); the message says why."""


@dataclass(frozen=True)
class Switch:
    """One change of motion: from ``at_s`` (session time, a control tick) over ``fade_s``."""

    at_s: float
    fade_s: float
    profile: HeaveProfile | None  # None: ramp to neutral and stay there
    name: str  # what platform/state's ``profile`` field says once it runs


@dataclass(frozen=True)
class MotionSchedule:
    """The base profile and the switches after it; ``motion`` is the composed profile."""

    base: HeaveProfile
    base_name: str
    switches: tuple[Switch, ...] = ()

    def __post_init__(self) -> None:
        motion = self.base
        last = -math.inf
        for sw in self.switches:
            if not sw.at_s > last:
                raise SwitchRefused(f"switches must come in increasing time: t = {sw.at_s} s after t = {last} s")
            last = sw.at_s
            new = NeutralHeave(duration_s=0.0) if sw.profile is None else sw.profile
            motion = CrossFade(motion, new, switch_s=sw.at_s, fade_s=sw.fade_s)
        object.__setattr__(self, "_motion", motion)

    @property
    def motion(self) -> HeaveProfile:
        """The whole motion as one profile (session time in, pose out)."""
        return self._motion  # type: ignore[attr-defined]

    def with_switch(self, switch: Switch) -> MotionSchedule:
        return MotionSchedule(self.base, self.base_name, self.switches + (switch,))

    def label_at(self, t_s: float) -> tuple[str, bool]:
        """(name of the profile playing at t, whether a cross-fade is under way)."""
        name, fading = self.base_name, False
        for sw in self.switches:
            if t_s >= sw.at_s:
                name, fading = sw.name, t_s < sw.at_s + sw.fade_s
        return name, fading


def tick_at_or_after(t_s: float, dt_s: float) -> int:
    """The first control tick k with k dt >= t (within TICK_EPS of a tick counts as that tick)."""
    return max(0, math.ceil(t_s / dt_s - TICK_EPS))


def check_window(envelope: Envelope, geometry: StewartGeometry, motion: HeaveProfile, dt_s: float,
                 start_s: float, end_s: float) -> EnvelopeViolation | None:
    """First tick in [start_s, end_s] where ``motion`` leaves the envelope (sample_index = the tick)."""
    first, last = tick_at_or_after(start_s, dt_s), math.floor(end_s / dt_s + TICK_EPS)
    ticks = range(first, last + 1)
    times = [k * dt_s for k in ticks]
    samples = [pose_sample_of(motion, t) for t in times]
    violation = check_series(envelope, geometry, times, [s.pose for s in samples], [s.velocity for s in samples],
                             [s.acceleration for s in samples])
    return None if violation is None else dataclasses.replace(violation, sample_index=first + violation.sample_index)


def plan_switch(schedule: MotionSchedule, profile: HeaveProfile | None, *, name: str, at_s: float, fade_s: float,
                earliest_s: float, dt_s: float, end_s: float, envelope: Envelope,
                geometry: StewartGeometry) -> MotionSchedule:
    """``schedule`` with a switch at the first tick at or after ``at_s``, checked from there to ``end_s``.

    ``earliest_s``: the first tick whose state has not been sent yet (a switch before it would
    rewrite motion already played). Raises ``SwitchRefused`` or ``EnvelopeError`` (first violating
    tick, DOF, limit, excess), and then nothing changes.
    """
    if not (math.isfinite(at_s) and math.isfinite(fade_s) and fade_s > 0.0):
        raise SwitchRefused(f"switch time {at_s!r} s and fade {fade_s!r} s must be finite, the fade > 0")
    start_s = tick_at_or_after(at_s, dt_s) * dt_s
    if start_s < earliest_s - TICK_EPS * dt_s:
        raise SwitchRefused(f"t = {at_s:.4f} s is already past: the platform has sent its motion up to "
                            f"t = {earliest_s - dt_s:.4f} s; the earliest switch now is t = {earliest_s:.4f} s")
    if start_s >= end_s:
        raise SwitchRefused(f"t = {at_s:.4f} s is at or after the session's end (t = {end_s:.4f} s)")
    if schedule.switches and start_s <= schedule.switches[-1].at_s:
        last = schedule.switches[-1]
        raise SwitchRefused(f"a switch to {last.name!r} is already scheduled at t = {last.at_s:.4f} s: a new one must "
                            "come after it")
    planned = schedule.with_switch(Switch(start_s, fade_s, profile, name))
    violation = check_window(envelope, geometry, planned.motion, dt_s, start_s, end_s)
    if violation is not None:
        raise EnvelopeError(violation)
    return planned
