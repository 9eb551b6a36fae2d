"""A motion reference unit (MRU) on the deck: what it reads, and its reading moved to the crane's base.

A real MRU's heave and surge are its accelerometers integrated twice and high-passed (else they drift): at
wave periods the filter leads in phase and loses a little amplitude, more the nearer the period is to its
corner. Its roll and pitch carry white noise and a constant bias. It outputs at its own rate, some time
after the instant it measured. Modelled here (docs/mru.md), per output instant, from the deck's true motion:

- heave and surge at the MRU's own point (rigid body: p + R(phi) a - a, a the MRU from the rotation centre),
  through a 2nd-order Butterworth high-pass (bilinear, at the output rate), plus a smooth slow error (2nd-order
  Gauss-Markov) whose stationary sigma is "X m or Y % of the amplitude, whichever is larger", the amplitude
  sqrt(2) x the running RMS of the true value (exponential window); their rates: the true rates through the same
  high-pass plus the error's own rate (position and rate stay consistent);
- pitch: true + bias + white noise; pitch rate: true + white noise;
- zero-order hold between outputs; the reading a control period sees is the one output `latency` before.

Every figure comes from a preset of the rig file's [mru] table, Froude-scaled to the rig (`rig_params`).
Noise comes from the run's "mru" stream, drawn in one fixed order, so the Python loop, the compiled loop
and the services read the same numbers. `deck_from_reading` is the controller's side: the reading moved
to the platform's rotation centre (whence joint 1, docs/conventions.md) with the MRU's own measured angle,
so an angle error becomes a position error through the lever arm.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

from .params import Mru, MruPreset
from .sensor_timing import SensorTimingError, output_every, preset_key, whole_periods  # noqa: F401  (re-exported)

NAN_READING = (math.nan,) * 6
PRESETS = ("high-grade", "mid-grade")


class InPlaneMotion(NamedTuple):
    """A point's in-plane motion: displacements from neutral and their rates, W axes."""

    surge_m: float
    heave_m: float
    pitch_rad: float
    surge_rate_mps: float
    heave_rate_mps: float
    pitch_rate_radps: float


class MruReading(InPlaneMotion):
    """What the MRU outputs, at its own point on the deck."""

    __slots__ = ()


class DeckTruth(InPlaneMotion):
    """The deck's true in-plane motion at the platform's rotation centre (what the platform generator gives)."""

    __slots__ = ()


@dataclass(frozen=True)
class MruParams:
    """One preset at the rig's scale, in control periods where it is timing."""

    angle_noise_rad: float
    angle_bias_sigma_rad: float
    rate_noise_radps: float
    heave_noise_m: float
    heave_noise_fraction: float
    heave_error_time_constant_s: float
    heave_corner_period_s: float
    heave_rms_window_s: float
    output_every: int  # control periods between outputs
    latency_periods: int
    lever_arm_m: tuple[float, float]  # the MRU from joint 1, deck axes
    base_offset_m: tuple[float, float]  # joint 1 from the rotation centre (geometry.base_offset_m)

    @property
    def mru_offset_m(self) -> tuple[float, float]:
        """The MRU from the platform's rotation centre, deck axes."""
        return (self.base_offset_m[0] + self.lever_arm_m[0], self.base_offset_m[1] + self.lever_arm_m[1])


def rig_params(spec: Mru, preset: str, control_dt_s: float, base_offset_m: tuple[float, float]) -> MruParams:
    """The preset Froude-scaled to the rig; SensorTimingError(key, why) when its timing is off the control grid."""
    p: MruPreset = getattr(spec, preset_key(preset))
    length, time = 1.0 / spec.froude_scale, 1.0 / math.sqrt(spec.froude_scale)

    table = f"mru.{preset_key(preset)}"
    every = output_every(p.output_period_s, control_dt_s, f"{table}.output_period_s", "MRU")
    latency_periods = whole_periods(p.latency_s, control_dt_s, f"{table}.latency_s", "MRU")
    return MruParams(
        angle_noise_rad=math.radians(p.angle_noise_deg), angle_bias_sigma_rad=math.radians(p.angle_bias_sigma_deg),
        rate_noise_radps=math.radians(p.rate_noise_degps) / time,  # an angle over a time
        heave_noise_m=p.heave_noise_m * length, heave_noise_fraction=p.heave_noise_fraction,
        heave_error_time_constant_s=p.heave_error_time_constant_s * time,
        heave_corner_period_s=p.heave_corner_period_s * time, heave_rms_window_s=spec.heave_rms_window_s * time,
        output_every=every, latency_periods=latency_periods,
        lever_arm_m=(float(spec.lever_arm_m[0]), float(spec.lever_arm_m[1])),
        base_offset_m=(float(base_offset_m[0]), float(base_offset_m[1])),
    )


def _rotate(phi: float, v: tuple[float, float]) -> tuple[float, float]:
    c, s = math.cos(phi), math.sin(phi)
    return (c * v[0] - s * v[1], s * v[0] + c * v[1])


def point_motion(truth: DeckTruth, offset_m: tuple[float, float]) -> tuple[float, float, float, float]:
    """(surge, heave, surge rate, heave rate) of the deck point at offset_m from the rotation centre:
    p + R(phi) a - a and p_dot + phi_dot J R(phi) a, phi = -pitch (docs/conventions.md)."""
    phi, phid = -truth.pitch_rad, -truth.pitch_rate_radps
    ra = _rotate(phi, offset_m)
    return (truth.surge_m + (ra[0] - offset_m[0]), truth.heave_m + (ra[1] - offset_m[1]),
            truth.surge_rate_mps - phid * ra[1], truth.heave_rate_mps + phid * ra[0])


def deck_from_reading(reading, params: MruParams) -> tuple[float, float, float, float, float, float]:
    """(surge, heave, phi, surge rate, heave rate, phi rate) of the rotation centre from a reading, moved there
    by the rigid body with the MRU's own measured pitch."""
    phi, phid = -reading[2], -reading[5]
    a = params.mru_offset_m
    ra = _rotate(phi, a)
    return (reading[0] - (ra[0] - a[0]), reading[1] - (ra[1] - a[1]), phi, reading[3] + phid * ra[1],
            reading[4] - phid * ra[0], phid)


class _HighPass:
    """2nd-order Butterworth high-pass, bilinear transform, direct form II transposed; starts at rest."""

    def __init__(self, corner_period_s: float, dt_s: float):
        wc, k = 2.0 * math.pi / corner_period_s, 2.0 / dt_s
        a0 = k * k + math.sqrt(2.0) * wc * k + wc * wc
        self.b0, self.b1, self.b2 = k * k / a0, -2.0 * k * k / a0, k * k / a0
        self.a1, self.a2 = (2.0 * wc * wc - 2.0 * k * k) / a0, (k * k - math.sqrt(2.0) * wc * k + wc * wc) / a0
        self.z1 = self.z2 = 0.0

    def __call__(self, x: float) -> float:
        y = self.b0 * x + self.z1
        self.z1 = self.b1 * x - self.a1 * y + self.z2
        self.z2 = self.b2 * x - self.a2 * y
        return y


class _SlowError:
    """A smooth slow error whose stationary sigma is max(floor, fraction x amplitude of the signal it rides on):
    white noise through two first-order lags of the error's time constant (2nd-order Gauss-Markov, so the error
    has a finite rate, as a real MRU's does), scaled to unit variance; returns (error, its rate)."""

    def __init__(self, params: MruParams, dt_s: float):
        self.floor, self.fraction = params.heave_noise_m, params.heave_noise_fraction
        a = self.a = math.exp(-dt_s / params.heave_error_time_constant_s)
        self.gain = math.sqrt(1.0 - a * a)
        self.unit = (1.0 + a) / math.sqrt(1.0 + a * a)  # the second lag's output variance is (1 + a^2) / (1 + a)^2
        self.alpha = dt_s / (params.heave_rms_window_s + dt_s)
        self.dt_s = dt_s
        self.mean_square = 0.0
        self.first = self.second = 0.0

    def __call__(self, true_value: float, draw: float) -> tuple[float, float]:
        self.mean_square += self.alpha * (true_value * true_value - self.mean_square)
        sigma = max(self.floor, self.fraction * math.sqrt(2.0 * self.mean_square))
        self.first = self.a * self.first + self.gain * sigma * draw
        previous = self.second
        self.second = self.a * self.second + (1.0 - self.a) * self.first
        return self.unit * self.second, self.unit * (self.second - previous) / self.dt_s


class MruModel:
    """One run's MRU: call `sample` once per control period, in order, with the deck's truth at that period."""

    DRAWS = 4  # per output: surge error, heave error, pitch noise, pitch-rate noise

    def __init__(self, params: MruParams, control_dt_s: float, stream=None):
        self.params = params
        self.stream = stream  # a hil.plant.sensors.NoiseStream, or None: no noise and no bias
        dt = control_dt_s * params.output_every
        self._filters = [_HighPass(params.heave_corner_period_s, dt) for _ in range(4)]
        self._errors = (_SlowError(params, dt), _SlowError(params, dt))
        self.pitch_bias_rad = params.angle_bias_sigma_rad * stream.normal() if stream is not None else 0.0
        self._k = 0
        self._held: tuple = NAN_READING
        self._outputs: deque = deque(maxlen=params.latency_periods + 1)

    def sample(self, truth: DeckTruth) -> MruReading:
        """The reading the MRU delivers at this control period."""
        p = self.params
        if self._k % p.output_every == 0:
            draws = self.stream.normals(self.DRAWS) if self.stream is not None else [0.0] * self.DRAWS
            x, z, xd, zd = point_motion(truth, p.mru_offset_m)
            hx, hz, hxd, hzd = self._filters
            surge_error, surge_error_rate = self._errors[0](x, draws[0])
            heave_error, heave_error_rate = self._errors[1](z, draws[1])
            pitch = truth.pitch_rad + self.pitch_bias_rad + p.angle_noise_rad * draws[2]
            self._held = (hx(x) + surge_error, hz(z) + heave_error, pitch, hxd(xd) + surge_error_rate,
                          hzd(zd) + heave_error_rate, truth.pitch_rate_radps + p.rate_noise_radps * draws[3])
        self._k += 1
        self._outputs.append(self._held)
        return MruReading(*self._outputs[0])
