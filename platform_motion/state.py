"""The platform's full motion state, composed from a profile and the geometry: at one instant, or as
arrays over many instants (platform_states: the same numbers, without an object per instant)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from platform_motion.pose import Pose, PoseAcceleration, PoseVelocity, rotation_matrix
from platform_motion.profiles import HeaveProfile, HeaveSample, PoseSample, pose_sample_of
from platform_motion.stewart import LegLengths, StewartGeometry, leg_lengths, leg_lengths_of


@dataclass(frozen=True)
class PlatformState:
    """What ``platform/state`` carries: pose, its rates, leg lengths, and heave on its own."""

    t_s: float  # profile time of this state
    pose: Pose
    velocity: PoseVelocity
    acceleration: PoseAcceleration
    leg_lengths_m: LegLengths  # leg order of ``stewart.leg_lengths``
    heave_m: float  # = pose.z_m, kept flat because the crane controller reads only heave
    heave_rate_mps: float
    heave_accel_mps2: float


def platform_state_at(profile: HeaveProfile, geometry: StewartGeometry, t_s: float) -> PlatformState:
    """State at profile time ``t_s``: the profile's full pose where it gives one (roll, pitch of recorded
    ship motion), else its heave with the other five DOF neutral; leg lengths through the inverse kinematics."""
    sample = pose_sample_of(profile, t_s)
    pose, velocity, acceleration = sample.pose, sample.velocity, sample.acceleration
    return PlatformState(
        t_s=t_s,
        pose=pose,
        velocity=velocity,
        acceleration=acceleration,
        leg_lengths_m=leg_lengths(geometry, pose),
        heave_m=pose.z_m,
        heave_rate_mps=velocity.z_mps,
        heave_accel_mps2=acceleration.z_mps2,
    )


@dataclass(frozen=True)
class PlatformStates:
    """platform_state_at at instants t_s, as arrays over them (the fields a planar plant and a heave
    controller read)."""

    t_s: np.ndarray  # (n,)
    heave_m: np.ndarray
    heave_rate_mps: np.ndarray
    heave_accel_mps2: np.ndarray
    roll_rad: np.ndarray
    pitch_rad: np.ndarray
    pitch_rate_radps: np.ndarray
    pitch_accel_radps2: np.ndarray
    leg_lengths_m: np.ndarray  # (n, 6)
    samples: list  # the profile's HeaveSample (pure heave) or PoseSample at each instant
    surge_m: np.ndarray  # the in-plane rest of the pose (x: the crane's plane is x-z) ...
    surge_rate_mps: np.ndarray
    surge_accel_mps2: np.ndarray
    sway_m: np.ndarray  # ... and what leaves the plane with roll
    yaw_rad: np.ndarray

    def state(self, i: int) -> PlatformState:
        """platform_state_at at instant i, from what was computed already."""
        sample = self.samples[i]
        if isinstance(sample, HeaveSample):
            sample = PoseSample.from_heave(sample)  # as pose_sample_of does for a pure-heave profile
        pose, velocity, acceleration = sample.pose, sample.velocity, sample.acceleration
        return PlatformState(float(self.t_s[i]), pose, velocity, acceleration, tuple(self.leg_lengths_m[i].tolist()),
                             pose.z_m, velocity.z_mps, acceleration.z_mps2)


def platform_states(profile: HeaveProfile, geometry: StewartGeometry, t_s: Sequence[float]) -> PlatformStates:
    """platform_state_at(profile, geometry, t) for every t in t_s, bit for bit (tests/test_platform_motion.py).

    A pure-heave profile is sampled for its heave alone (its other five DOF are neutral: zero, as Pose's
    defaults); the leg lengths are computed for all instants at once."""
    times = np.asarray(t_s, dtype=np.float64)
    n = len(times)
    if getattr(profile, "pose_sample", None) is None:
        samples = [profile.sample(t) for t in times.tolist()]
        heave = np.array([(s.heave_m, s.heave_rate_mps, s.heave_accel_mps2) for s in samples]).reshape(n, 3)
        zero = np.zeros(n)
        legs = leg_lengths_of(geometry, 0.0, 0.0, heave[:, 0], rotation_matrix(0.0, 0.0, 0.0), np.sqrt)
        return PlatformStates(times, heave[:, 0].copy(), heave[:, 1].copy(), heave[:, 2].copy(), zero, zero.copy(),
                              zero.copy(), zero.copy(), np.stack(legs, axis=1).reshape(n, 6), samples, zero.copy(),
                              zero.copy(), zero.copy(), zero.copy(), zero.copy())
    samples = [pose_sample_of(profile, t) for t in times.tolist()]
    cols = np.array([(s.pose.x_m, s.pose.y_m, s.pose.z_m, s.pose.roll_rad, s.pose.pitch_rad, s.velocity.z_mps,
                      s.velocity.pitch_radps, s.acceleration.z_mps2, s.acceleration.pitch_radps2, s.velocity.x_mps,
                      s.acceleration.x_mps2, s.pose.yaw_rad) for s in samples]
                    ).reshape(n, 12)
    rows = [rotation_matrix(s.pose.roll_rad, s.pose.pitch_rad, s.pose.yaw_rad) for s in samples]
    rotation = tuple(tuple(np.array([r[i][j] for r in rows]) for j in range(3)) for i in range(3))
    legs = leg_lengths_of(geometry, cols[:, 0], cols[:, 1], cols[:, 2], rotation, np.sqrt)
    return PlatformStates(times, cols[:, 2].copy(), cols[:, 5].copy(), cols[:, 7].copy(), cols[:, 3].copy(),
                          cols[:, 4].copy(), cols[:, 6].copy(), cols[:, 8].copy(), np.stack(legs, axis=1).reshape(n, 6),
                          samples, cols[:, 0].copy(), cols[:, 9].copy(), cols[:, 10].copy(), cols[:, 1].copy(),
                          cols[:, 11].copy())
