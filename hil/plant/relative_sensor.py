"""The relative-position sensor of ship to ship: what the controller is given of the followed point on the second
vessel (a laser tracker on a reflector, a relative (moving-baseline) DGPS).

Modelled here (docs/ship-to-ship.md, "The relative-position sensor"), per output instant, from the point's true
displacement in W and its rates:

- position: true + a constant bias per axis (drawn once per run) + white noise (horizontal, vertical sigmas);
- velocity: true + white noise;
- acceleration: not measured; the true one of the measured instant, delayed and held with the rest (the
  feed-forward's, as the MRU's path takes the deck's accelerations from platform/state);
- zero-order hold between outputs (one every `output_every` control periods, the first at period 0);
- latency: the controller sees at period k the output formed at period k - latency_periods exactly (nothing
  before the first: None);
- each output's age (`age_periods`: latency + the periods since it was measured), as a time-stamped output
  tells its reader: what the controller's lead (crane_controller.target_follow.lead_sample) extrapolates over.

Every figure comes from a preset of the rig file's [target_sensor] table, Froude-scaled to the rig
(`rig_params`). Noise comes from one seeded stream, the bias first (horizontal, vertical), then four draws per
output (position x, z, velocity x, z) whatever the truth, so every layout that calls `sample` once per control
period draws the same numbers.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from .params import TargetSensor, TargetSensorPreset
from .sensor_timing import SensorTimingError, output_every, preset_key, whole_periods  # noqa: F401  (re-exported)

PRESETS = ("laser-tracker", "rel-dgps")
TRUTH = "truth"  # no sensor: the controller takes the target's stated motion

# A point's motion in W: (x, z, x rate, z rate, x accel, z accel), SI.
PointMotion = tuple[float, float, float, float, float, float]


@dataclass(frozen=True)
class RelativeSensorParams:
    """One preset at the rig's scale, in control periods where it is timing."""

    position_noise_m: tuple[float, float]  # (horizontal, vertical), 1 sigma per output
    position_bias_sigma_m: float  # each axis
    velocity_noise_mps: float  # each axis, 1 sigma per output
    output_every: int  # control periods between outputs
    latency_periods: int


def rig_params(spec: TargetSensor, preset: str, control_dt_s: float) -> RelativeSensorParams:
    """The preset Froude-scaled to the rig; SensorTimingError(key, why) when its timing is off the grid."""
    p: TargetSensorPreset = getattr(spec, preset_key(preset))
    length, velocity = 1.0 / spec.froude_scale, 1.0 / math.sqrt(spec.froude_scale)

    table = f"target_sensor.{preset_key(preset)}"
    every = output_every(p.output_period_s, control_dt_s, f"{table}.output_period_s", "sensor")
    latency_periods = whole_periods(p.latency_s, control_dt_s, f"{table}.latency_s", "sensor")
    return RelativeSensorParams(
        position_noise_m=(p.position_noise_horizontal_m * length, p.position_noise_vertical_m * length),
        position_bias_sigma_m=p.position_bias_sigma_m * length, velocity_noise_mps=p.velocity_noise_mps * velocity,
        output_every=every, latency_periods=latency_periods,
    )


class RelativeSensorModel:
    """One run's sensor: call `sample` once per control period, in order, with the point's truth at that period
    (None: none known yet)."""

    DRAWS = 4  # per output: position x, z, velocity x, z

    def __init__(self, params: RelativeSensorParams, stream=None):
        self.params = params
        self.stream = stream  # a hil.plant.sensors.NoiseStream, or None: no noise and no bias
        sigma = params.position_bias_sigma_m
        self.bias_m = (sigma * stream.normal(), sigma * stream.normal()) if stream is not None else (0.0, 0.0)
        self._k = 0
        self._held: PointMotion | None = None
        self._held_k = 0  # the control period the held output measured
        self._outputs: deque = deque([(0, None)] * params.latency_periods, maxlen=params.latency_periods + 1)
        self.age_periods = 0  # of the output `sample` last delivered: periods since its measured instant

    def sample(self, truth: PointMotion | None) -> PointMotion | None:
        """What the sensor delivers at this control period (None: no output yet); `age_periods` then says how old
        it is (latency + the periods it has been held), what a time-stamped sensor output tells its reader."""
        p = self.params
        if self._k % p.output_every == 0:
            self._held_k = self._k
            draws = self.stream.normals(self.DRAWS) if self.stream is not None else [0.0] * self.DRAWS
            if truth is None:
                self._held = None
            else:
                (nh, nv), nd, (bh, bv) = p.position_noise_m, p.velocity_noise_mps, self.bias_m
                self._held = (truth[0] + bh + nh * draws[0], truth[1] + bv + nv * draws[1],
                              truth[2] + nd * draws[2], truth[3] + nd * draws[3], truth[4], truth[5])
        self._outputs.append((self._held_k, self._held))
        measured_k, out = self._outputs[0]
        self.age_periods = self._k - measured_k
        self._k += 1
        return out
