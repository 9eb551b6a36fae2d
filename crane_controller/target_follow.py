"""Ship to ship: the tool point follows a point on a second vessel, and what it does when that point goes stale.

The target's motion arrives as samples of the target point's displacement in W from its neutral position
(`point_motion`, from the second platform's pose, rates and accelerations). While following, the tool-point
reference is the move's reference plus that displacement (position, velocity, acceleration: the velocity
and acceleration are the feed-forward), on top of the controller's own deck compensation (controller.step_on).

A sample older than `stale_after_s` is stale: the reference then holds the last target (position only, no
velocity, so the tool holds still in W while the deck compensation goes on) for at most `hold_s`. A fresh
sample within that time resumes following through a minimum-jerk blend over `resume_s` from the held point
(no step). Past `hold_s` the ship-to-ship move ends for good: the tool holds the last target in W. Each
change is an event (kind, detail) the caller logs.

A measured sample (a relative-position sensor's, held between outputs and late) can be led over its age
(`lead_sample`): extrapolated to the present by its velocity ("velocity"), or by its velocity and acceleration
("acceleration"), before it is followed.

Pure: no I/O, no clock; time comes with each call.
"""
from __future__ import annotations

import math
from typing import NamedTuple

from .trajectory import ToolReference

FOLLOWING, HOLDING, ENDED = "following", "holding", "ended"
LEADS = ("off", "velocity", "acceleration")  # target.lead: how a measured sample is brought up to the present
STALE_SLACK_S = 1e-9  # session times are sums of periods: k dt - j dt may miss a multiple of dt by rounding


class TargetSample(NamedTuple):
    t_s: float  # the sample's session time (its header t)
    position_m: tuple[float, float]  # the target point's displacement from neutral, W (x horizontal, z up)
    velocity_mps: tuple[float, float]
    accel_mps2: tuple[float, float]


class FollowParams(NamedTuple):
    stale_after_s: float  # a sample older than this (session time) is stale
    hold_s: float  # stale: hold the last target this long, then end the move
    resume_s: float  # a fresh sample within hold_s: blend back onto the target over this long


class TargetTrack(NamedTuple):
    mode: str  # FOLLOWING | HOLDING | ENDED
    held_m: tuple[float, float]  # the last target displacement used (held while HOLDING / ENDED)
    last_sample_t_s: float  # header t of the newest sample taken (-inf: none yet)
    stale_since_s: float  # the tick it went stale (HOLDING)
    blend_m: tuple[float, float]  # resuming: held - target at the resume, faded out by minimum jerk
    blend_start_s: float  # -inf: no blend in progress


TRACK_START = TargetTrack(FOLLOWING, (0.0, 0.0), -math.inf, 0.0, (0.0, 0.0), -math.inf)


def point_motion(point_m: tuple[float, float], surge_m: float, heave_m: float, pitch_rad: float,
                 surge_rate_mps: float, heave_rate_mps: float, pitch_rate_radps: float, surge_accel_mps2: float,
                 heave_accel_mps2: float, pitch_accel_radps2: float) -> tuple[tuple[float, float], ...]:
    """(position, velocity, acceleration) in W of the displacement from neutral of a point `point_m` (its deck's
    x, z from that platform's rotation centre) on a platform at this pose: p + R(phi) a - a, phi = -pitch
    (docs/conventions.md, "Frames")."""
    phi, phid, phidd = -pitch_rad, -pitch_rate_radps, -pitch_accel_radps2
    c, s = math.cos(phi), math.sin(phi)
    ax, az = point_m
    rx, rz = c * ax - s * az, s * ax + c * az  # R(phi) a
    # d/dt R a = phid J R a, J the quarter turn; d2/dt2 = phidd J R a - phid^2 R a
    return ((surge_m + rx - ax, heave_m + rz - az),
            (surge_rate_mps - phid * rz, heave_rate_mps + phid * rx),
            (surge_accel_mps2 - phidd * rz - phid * phid * rx, heave_accel_mps2 + phidd * rx - phid * phid * rz))


def lead_sample(sample: TargetSample, age_s: float, lead: str) -> TargetSample:
    """`sample`, measured `age_s` ago, extrapolated to now: "off" as it is; "velocity" at constant velocity (its
    position moved by v age); "acceleration" at constant acceleration (position + v age + a age^2 / 2, velocity +
    a age). The stamp t_s stays the sample's: staleness is the stream's, not the lead's."""
    if lead == "off" or age_s == 0.0:
        return sample
    (x, z), (vx, vz), (ax, az) = sample.position_m, sample.velocity_mps, sample.accel_mps2
    if lead == "velocity":
        return sample._replace(position_m=(x + vx * age_s, z + vz * age_s))
    if lead == "acceleration":
        half = 0.5 * age_s * age_s
        return sample._replace(position_m=(x + vx * age_s + ax * half, z + vz * age_s + az * half),
                               velocity_mps=(vx + ax * age_s, vz + az * age_s))
    raise ValueError(f"lead: expected one of {LEADS}, got {lead!r}")


def _min_jerk(tau: float) -> tuple[float, float, float]:
    """s, ds/dtau, d2s/dtau2 of the minimum-jerk blend 10 tau^3 - 15 tau^4 + 6 tau^5 (clamped to [0, 1])."""
    if tau >= 1.0:
        return 1.0, 0.0, 0.0
    return (tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau), 30.0 * tau * tau * (1.0 - tau) ** 2,
            60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau))


def follow(params: FollowParams, track: TargetTrack, t_s: float, sample: TargetSample | None,
           ref: ToolReference) -> tuple[TargetTrack, ToolReference, tuple[str, str] | None]:
    """The reference at t_s: `ref` (the move's, in W) plus the target's motion as `track` and the newest
    `sample` (None: none received yet, or none this tick) allow; the new track and an event, if any."""
    event = None
    fresh = sample is not None and t_s - sample.t_s <= params.stale_after_s + STALE_SLACK_S
    mode = track.mode
    if mode == ENDED:
        return track, _plus(ref, track.held_m), None
    if mode == FOLLOWING and not fresh:
        if track.last_sample_t_s == -math.inf and sample is None:
            return track, ref, None  # nothing received yet (the target starts at neutral): the move's own reference
        age = t_s - (sample.t_s if sample is not None else track.last_sample_t_s)
        track = track._replace(mode=HOLDING, stale_since_s=t_s)
        event = ("target_stale", f"target/state is {age:.4f} s old at t = {t_s:.4f} s (stale after "
                                 f"{params.stale_after_s:g} s): holding the last target for up to {params.hold_s:g} s")
        mode = HOLDING
    if mode == HOLDING:
        if fresh:  # back within the hold: blend from the held point onto the target
            tgt = sample.position_m
            track = track._replace(mode=FOLLOWING, blend_m=(track.held_m[0] - tgt[0], track.held_m[1] - tgt[1]),
                                   blend_start_s=t_s)
            event = ("target_resumed", f"target/state fresh again at t = {t_s:.4f} s after "
                                       f"{t_s - track.stale_since_s:.4f} s: following, blended in over "
                                       f"{params.resume_s:g} s")
        elif t_s - track.stale_since_s >= params.hold_s:
            held = track.held_m
            event = ("target_lost", f"no fresh target/state for {t_s - track.stale_since_s:.4f} s at t = {t_s:.4f} s: "
                                    f"ship-to-ship move ended, the tool holds the last target "
                                    f"[{ref.position_m[0] + held[0]:.4f}, {ref.position_m[1] + held[1]:.4f}] m in W")
            return track._replace(mode=ENDED), _plus(ref, held), event
        else:
            return track, _plus(ref, track.held_m), event
    # FOLLOWING on a fresh sample
    pos, vel, acc = sample.position_m, sample.velocity_mps, sample.accel_mps2
    if track.blend_start_s != -math.inf:
        tau = (t_s - track.blend_start_s) / params.resume_s if params.resume_s > 0.0 else 1.0
        if tau >= 1.0:
            track = track._replace(blend_start_s=-math.inf, blend_m=(0.0, 0.0))
        else:
            s, sd, sdd = _min_jerk(tau)
            b, T = track.blend_m, params.resume_s
            pos = (pos[0] + (1.0 - s) * b[0], pos[1] + (1.0 - s) * b[1])
            vel = (vel[0] - sd / T * b[0], vel[1] - sd / T * b[1])
            acc = (acc[0] - sdd / T**2 * b[0], acc[1] - sdd / T**2 * b[1])
    track = track._replace(held_m=pos, last_sample_t_s=sample.t_s)
    out = ToolReference((ref.position_m[0] + pos[0], ref.position_m[1] + pos[1]),
                        (ref.velocity_mps[0] + vel[0], ref.velocity_mps[1] + vel[1]),
                        (ref.accel_mps2[0] + acc[0], ref.accel_mps2[1] + acc[1]))
    return track, out, event


def _plus(ref: ToolReference, held_m: tuple[float, float]) -> ToolReference:
    """The move's reference moved by the held target: its velocity and acceleration only (the target holds)."""
    return ToolReference((ref.position_m[0] + held_m[0], ref.position_m[1] + held_m[1]), ref.velocity_mps,
                         ref.accel_mps2)
