"""Heave profiles: analytic heave, heave rate and heave acceleration as functions of time.

Profile time ``t_s`` starts at 0 when the profile is started (the generator maps session
time onto it) and the profile is over at ``t_s = duration_s`` (``math.inf``: until it is
cancelled). Heave is the platform's vertical displacement from its neutral height, up
positive. Every profile starts at rest at neutral and, when it has a finite ``duration_s``,
ends at rest at neutral: the fade windows are septic smoothsteps, so position, rate and
acceleration are continuous (C2, jerk too) and every derivative is analytic.

A profile that also moves roll and pitch (recorded ship motion) adds ``pose_sample(t)``
returning a ``PoseSample``; ``pose_sample_of`` gives one for any profile (pure heave: the
other five DOF stay neutral), so ``platform_state_at`` keeps working for pure heave.

Here: ``SineHeave``, ``MultiSineHeave`` (a sum of sines, also the carrier of the irregular
sea states of ``platform_motion.sea_state``) and ``NeutralHeave``. Recorded motion lives in
``platform_motion.recorded``, switching between profiles in ``platform_motion.crossfade``.
"""

from __future__ import annotations

import math
from dataclasses import KW_ONLY, dataclass
from typing import Protocol, Sequence, runtime_checkable

import numpy as np

from platform_motion.pose import Pose, PoseAcceleration, PoseVelocity


class ProfileError(ValueError):
    """A profile built with parameters it cannot honour."""


@dataclass(frozen=True)
class HeaveSample:
    """Heave and its first two time derivatives at one instant."""

    heave_m: float
    heave_rate_mps: float
    heave_accel_mps2: float


@dataclass(frozen=True)
class PoseSample:
    """The full pose and its first two time derivatives at one instant (frames: ``platform_motion.pose``)."""

    pose: Pose
    velocity: PoseVelocity
    acceleration: PoseAcceleration

    @property
    def heave(self) -> HeaveSample:
        """The heave part alone."""
        return HeaveSample(self.pose.z_m, self.velocity.z_mps, self.acceleration.z_mps2)

    @classmethod
    def from_heave(cls, sample: HeaveSample) -> PoseSample:
        """Pure heave: the other five DOF at neutral and at rest."""
        return cls(
            Pose(z_m=sample.heave_m),
            PoseVelocity(z_mps=sample.heave_rate_mps),
            PoseAcceleration(z_mps2=sample.heave_accel_mps2),
        )


@runtime_checkable
class HeaveProfile(Protocol):
    """What the motion generator needs of a heave profile."""

    @property
    def duration_s(self) -> float:
        """Profile time at which the profile is over (math.inf: runs until cancelled)."""
        ...

    def sample(self, t_s: float) -> HeaveSample:
        """Heave, rate and acceleration at profile time ``t_s`` (pure: same t, same answer)."""
        ...


@runtime_checkable
class PoseProfile(HeaveProfile, Protocol):
    """A profile that moves more than heave (its ``sample`` still gives the heave alone)."""

    def pose_sample(self, t_s: float) -> PoseSample:
        """Pose, rates and accelerations at profile time ``t_s`` (pure)."""
        ...


def pose_sample_of(profile: HeaveProfile, t_s: float) -> PoseSample:
    """``profile.pose_sample(t_s)`` where the profile has one, else its heave as a pure-heave pose."""
    pose_sample = getattr(profile, "pose_sample", None)
    if pose_sample is not None:
        return pose_sample(t_s)
    return PoseSample.from_heave(profile.sample(t_s))


@dataclass(frozen=True)
class NeutralHeave:
    """The platform held at neutral."""

    duration_s: float = math.inf

    def __post_init__(self) -> None:
        if not self.duration_s >= 0.0:
            raise ProfileError(f"NeutralHeave: duration_s must be >= 0, got {self.duration_s!r}")

    def sample(self, t_s: float) -> HeaveSample:
        return HeaveSample(0.0, 0.0, 0.0)


def smoothstep7(u: float) -> tuple[float, float, float]:
    """Septic smoothstep on [0, 1] and its first two derivatives with respect to u.

    s = 35u^4 - 84u^5 + 70u^6 - 20u^7 goes 0 -> 1 with zero 1st, 2nd and 3rd derivatives at
    both ends, so a window built from it keeps position, rate, acceleration and jerk continuous.
    """
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0
    u2 = u * u
    u3 = u2 * u
    value = u3 * u * (35.0 + u * (-84.0 + u * (70.0 - 20.0 * u)))
    first = 140.0 * u3 * (1.0 - u) ** 3
    second = 420.0 * u2 * (1.0 - u) ** 2 * (1.0 - 2.0 * u)
    return value, first, second


def fade_window(t_s: float, *, ramp_s: float, start_s: float = 0.0, end_s: float = math.inf) -> tuple[float, float, float]:
    """Window 0 -> 1 over ``[start_s, start_s + ramp_s]``, 1 -> 0 over ``[end_s - ramp_s, end_s]``; d/dt, d2/dt2.

    Built from ``smoothstep7``, so multiplying a signal by it (product rule for the
    derivatives) starts and ends the signal at rest with continuous rate and acceleration.
    """
    value, first, second = smoothstep7((t_s - start_s) / ramp_s)
    scale = 1.0 / ramp_s
    first *= scale
    second *= scale * scale
    if math.isfinite(end_s):
        out_value, out_first, out_second = smoothstep7((end_s - t_s) / ramp_s)
        out_first *= -scale  # d/dt of (end - t) is -1
        out_second *= scale * scale
        value, first, second = (
            value * out_value,
            first * out_value + value * out_first,
            second * out_value + 2.0 * first * out_first + value * out_second,
        )
    return value, first, second


def smoothstep7_array(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``smoothstep7`` over an array (same values)."""
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    value = u**4 * (35.0 + u * (-84.0 + u * (70.0 - 20.0 * u)))
    first = 140.0 * u**3 * (1.0 - u) ** 3
    second = 420.0 * u**2 * (1.0 - u) ** 2 * (1.0 - 2.0 * u)
    return value, first, second


def fade_window_array(
    t_s: np.ndarray, *, ramp_s: float, start_s: float = 0.0, end_s: float = math.inf
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``fade_window`` over an array of times (same values)."""
    t = np.asarray(t_s, dtype=float)
    scale = 1.0 / ramp_s
    value, first, second = smoothstep7_array((t - start_s) * scale)
    first, second = first * scale, second * scale * scale
    if math.isfinite(end_s):
        out_value, out_first, out_second = smoothstep7_array((end_s - t) * scale)
        out_first, out_second = -out_first * scale, out_second * scale * scale
        value, first, second = (
            value * out_value,
            first * out_value + value * out_first,
            second * out_value + 2.0 * first * out_first + value * out_second,
        )
    return value, first, second


def windowed(
    signal: tuple[float, float, float], window: tuple[float, float, float]
) -> tuple[float, float, float]:
    """Product rule: (w x, (w x)', (w x)'') from (x, x', x'') and (w, w', w'')."""
    x, xd, xdd = signal
    w, wd, wdd = window
    return w * x, wd * x + w * xd, wdd * x + 2.0 * wd * xd + w * xdd


@dataclass(frozen=True)
class SineHeave:
    """``amplitude_m * sin(2 pi f (t - start_s) + phase_rad)``, faded in and out smoothly.

    Zero before ``start_s``; over ``ramp_in_s`` from ``start_s`` the sine is multiplied by a
    septic smoothstep window, so heave, rate and acceleration all start at exactly zero and
    join the plain sine without a jump. With a finite ``duration_s`` the same window fades it
    out over the last ``ramp_in_s`` before ``duration_s``, ending at rest at neutral.
    Derivatives are analytic (product rule), not differenced.
    """

    amplitude_m: float
    frequency_hz: float
    phase_rad: float = 0.0
    _: KW_ONLY
    ramp_in_s: float  # length of the fade-in (and of the fade-out, if duration_s is finite)
    start_s: float = 0.0  # profile time at which the fade-in begins
    duration_s: float = math.inf  # profile time at which the fade-out has ended

    def __post_init__(self) -> None:
        if not (math.isfinite(self.amplitude_m) and self.amplitude_m >= 0.0):
            raise ProfileError(f"SineHeave: amplitude_m must be finite and >= 0, got {self.amplitude_m!r}")
        if not (math.isfinite(self.frequency_hz) and self.frequency_hz > 0.0):
            raise ProfileError(f"SineHeave: frequency_hz must be finite and > 0, got {self.frequency_hz!r}")
        if not math.isfinite(self.phase_rad):
            raise ProfileError(f"SineHeave: phase_rad must be finite, got {self.phase_rad!r}")
        if not (math.isfinite(self.ramp_in_s) and self.ramp_in_s > 0.0):
            # A zero ramp would start the platform with a step in rate or acceleration.
            raise ProfileError(f"SineHeave: ramp_in_s must be finite and > 0, got {self.ramp_in_s!r}")
        if not (math.isfinite(self.start_s) and self.start_s >= 0.0):
            raise ProfileError(f"SineHeave: start_s must be finite and >= 0, got {self.start_s!r}")
        if not self.duration_s >= self.start_s + 2.0 * self.ramp_in_s:
            raise ProfileError(
                f"SineHeave: duration_s ({self.duration_s!r} s) must leave room for the fade-in and "
                f"fade-out: at least start_s + 2 * ramp_in_s = {self.start_s + 2.0 * self.ramp_in_s} s"
            )

    def _window(self, t_s: float) -> tuple[float, float, float]:
        """Fade window and its first two time derivatives."""
        return fade_window(t_s, ramp_s=self.ramp_in_s, start_s=self.start_s, end_s=self.duration_s)

    def sample(self, t_s: float) -> HeaveSample:
        if t_s <= self.start_s or t_s >= self.duration_s:
            return HeaveSample(0.0, 0.0, 0.0)
        omega_radps = 2.0 * math.pi * self.frequency_hz
        angle_rad = omega_radps * (t_s - self.start_s) + self.phase_rad
        sine = self.amplitude_m * math.sin(angle_rad)
        sine_rate = self.amplitude_m * omega_radps * math.cos(angle_rad)
        sine_accel = -omega_radps * omega_radps * sine
        window, window_rate, window_accel = self._window(t_s)
        return HeaveSample(
            heave_m=window * sine,
            heave_rate_mps=window_rate * sine + window * sine_rate,
            heave_accel_mps2=window_accel * sine + 2.0 * window_rate * sine_rate + window * sine_accel,
        )


def _finite_array(name: str, values: Sequence[float], owner: str) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.ndim != 1 or not np.all(np.isfinite(array)):
        raise ProfileError(f"{owner}: {name} must be a 1-D sequence of finite numbers")
    return array


@dataclass(frozen=True)
class MultiSineHeave:
    """``sum_i a_i sin(2 pi f_i (t - start_s) + phi_i)``, faded in and out like ``SineHeave``.

    The irregular sea states of ``platform_motion.sea_state`` are MultiSineHeaves with many
    components. ``sample_array`` evaluates a whole time vector at once (previews, tests).
    """

    amplitudes_m: tuple[float, ...]
    frequencies_hz: tuple[float, ...]
    phases_rad: tuple[float, ...]
    _: KW_ONLY
    ramp_s: float  # length of the fade-in (and fade-out, if duration_s is finite)
    start_s: float = 0.0  # profile time at which the fade-in begins
    duration_s: float = math.inf  # profile time at which the fade-out has ended

    def __post_init__(self) -> None:
        owner = type(self).__name__
        amplitudes = _finite_array("amplitudes_m", self.amplitudes_m, owner)
        frequencies = _finite_array("frequencies_hz", self.frequencies_hz, owner)
        phases = _finite_array("phases_rad", self.phases_rad, owner)
        if not len(amplitudes) == len(frequencies) == len(phases) >= 1:
            raise ProfileError(
                f"{owner}: amplitudes_m, frequencies_hz and phases_rad need equal lengths >= 1, got "
                f"{len(amplitudes)}, {len(frequencies)}, {len(phases)}"
            )
        if np.any(amplitudes < 0.0):
            raise ProfileError(f"{owner}: every amplitude must be >= 0")
        if np.any(frequencies <= 0.0):
            raise ProfileError(f"{owner}: every frequency must be > 0")
        if not (math.isfinite(self.ramp_s) and self.ramp_s > 0.0):
            raise ProfileError(f"{owner}: ramp_s must be finite and > 0, got {self.ramp_s!r}")
        if not (math.isfinite(self.start_s) and self.start_s >= 0.0):
            raise ProfileError(f"{owner}: start_s must be finite and >= 0, got {self.start_s!r}")
        if not self.duration_s >= self.start_s + 2.0 * self.ramp_s:
            raise ProfileError(
                f"{owner}: duration_s ({self.duration_s!r} s) must leave room for the fade-in and fade-out: "
                f"at least start_s + 2 * ramp_s = {self.start_s + 2.0 * self.ramp_s} s"
            )
        # Cached numpy views; excluded from eq/hash by living outside the dataclass fields.
        object.__setattr__(self, "_a", amplitudes)
        object.__setattr__(self, "_w", 2.0 * math.pi * frequencies)
        object.__setattr__(self, "_phi", phases)

    @property
    def component_count(self) -> int:
        return len(self.amplitudes_m)

    def _carrier(self, t_s: float) -> tuple[float, float, float]:
        angle = self._w * (t_s - self.start_s) + self._phi
        a_sin = self._a * np.sin(angle)
        a_cos = self._a * np.cos(angle)
        return float(a_sin.sum()), float((self._w * a_cos).sum()), float(-(self._w * self._w * a_sin).sum())

    def sample(self, t_s: float) -> HeaveSample:
        if t_s <= self.start_s or t_s >= self.duration_s:
            return HeaveSample(0.0, 0.0, 0.0)
        window = fade_window(t_s, ramp_s=self.ramp_s, start_s=self.start_s, end_s=self.duration_s)
        return HeaveSample(*windowed(self._carrier(t_s), window))

    def sample_array(self, t_s: np.ndarray, chunk: int = 2048) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Heave, rate, acceleration at every time of ``t_s`` (vectorised; same values as ``sample``)."""
        t = np.asarray(t_s, dtype=float)
        z, zd, zdd = np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)
        for lo in range(0, len(t), chunk):
            tc = t[lo : lo + chunk]
            angle = np.outer(tc - self.start_s, self._w) + self._phi
            a_sin = np.sin(angle) * self._a
            a_cos = np.cos(angle) * self._a
            z[lo : lo + chunk] = a_sin.sum(axis=1)
            zd[lo : lo + chunk] = a_cos @ self._w
            zdd[lo : lo + chunk] = -(a_sin @ (self._w * self._w))
        w, wd, wdd = fade_window_array(t, ramp_s=self.ramp_s, start_s=self.start_s, end_s=self.duration_s)
        out = (w * z, wd * z + w * zd, wdd * z + 2.0 * wd * zd + w * zdd)
        outside = (t <= self.start_s) | (t >= self.duration_s)
        for array in out:
            array[outside] = 0.0
        return out


@dataclass(frozen=True)
class TiltedSine:
    """A heave profile plus roll, pitch and surge sines: ``roll_amplitude_rad sin(2 pi f t + roll_phase_rad)``,
    the same for pitch and surge (m), faded in and out over ``ramp_s`` like ``SineHeave`` (a ``PoseProfile``).

    The moving-base case of the simulated plant (it feels pitch and surge in the crane's plane, roll out of it).
    """

    heave: HeaveProfile
    frequency_hz: float
    roll_amplitude_rad: float = 0.0
    pitch_amplitude_rad: float = 0.0
    roll_phase_rad: float = 0.0
    pitch_phase_rad: float = 0.0
    surge_amplitude_m: float = 0.0
    surge_phase_rad: float = 0.0
    _: KW_ONLY
    ramp_s: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.frequency_hz) and self.frequency_hz > 0.0):
            raise ProfileError(f"TiltedSine: frequency_hz must be finite and > 0, got {self.frequency_hz!r}")
        if not (math.isfinite(self.ramp_s) and self.ramp_s > 0.0):
            raise ProfileError(f"TiltedSine: ramp_s must be finite and > 0, got {self.ramp_s!r}")

    @property
    def duration_s(self) -> float:
        return self.heave.duration_s

    def sample(self, t_s: float) -> HeaveSample:
        return self.heave.sample(t_s)

    def _angle(self, t_s: float, amplitude_rad: float, phase_rad: float) -> tuple[float, float, float]:
        w = 2.0 * math.pi * self.frequency_hz
        a = w * t_s + phase_rad
        carrier = (amplitude_rad * math.sin(a), amplitude_rad * w * math.cos(a), -amplitude_rad * w * w * math.sin(a))
        return windowed(carrier, fade_window(t_s, ramp_s=self.ramp_s, end_s=self.duration_s))

    def pose_sample(self, t_s: float) -> PoseSample:
        h = pose_sample_of(self.heave, t_s)
        if t_s <= 0.0 or t_s >= self.duration_s:
            return h
        r, rd, rdd = self._angle(t_s, self.roll_amplitude_rad, self.roll_phase_rad)
        p, pd, pdd = self._angle(t_s, self.pitch_amplitude_rad, self.pitch_phase_rad)
        pose, vel, acc = h.pose, h.velocity, h.acceleration
        x, xd, xdd = self._angle(t_s, self.surge_amplitude_m, self.surge_phase_rad)  # the same window, in m
        x, xd, xdd = pose.x_m + x, vel.x_mps + xd, acc.x_mps2 + xdd
        return PoseSample(
            Pose(x, pose.y_m, pose.z_m, r, p, pose.yaw_rad),
            PoseVelocity(xd, vel.y_mps, vel.z_mps, rd, pd, vel.yaw_radps),
            PoseAcceleration(xdd, acc.y_mps2, acc.z_mps2, rdd, pdd, acc.yaw_radps2),
        )
