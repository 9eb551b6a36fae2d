"""What the rig's sensors report, with seeded noise: one random stream per source.

Sources (each its own stream, so adding one never shifts another's numbers): the telescope
potentiometer, the pendulum gyro, the pendulum accelerometer, the pressure transducers, the
platform's leg-length feedback, and the MRU (hil.plant.mru, when a scenario reads the deck from one). Encoders are exact up to their counts.
"""
from __future__ import annotations

import math
import operator
import zlib
from typing import NamedTuple

import numpy as np
from numba.extending import register_jitable

from . import dynamics as dyn
from .model import LEVEL, DeckMotion, base_vector
from .mru import NAN_READING, DeckTruth, MruModel, MruParams
from .params import Sensors

SOURCES = ("telescope_pot", "imu_gyro", "imu_accel", "pressure", "leg_length", "mru")
# The readings a scenario's sensor_fault may act on, and the unit of each (a fault's value is in it).
SENSOR_UNITS = {"joint1": "rad", "joint2": "rad", "telescope": "m", "gyro": "rad/s", "accel_tangential": "m/s^2",
                "accel_radial": "m/s^2", "pressure1": "Pa", "pressure2": "Pa", "pressure3": "Pa", "legs": "m"}
SENSORS = tuple(SENSOR_UNITS)


class NoiseStream:
    """Standard normals from one seeded generator, drawn in blocks (same sequence as one at a time)."""

    def __init__(self, seed: int, source: str, block: int = 4096):
        self._rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, zlib.crc32(source.encode())])))
        self._block = block
        self._buf = self._rng.standard_normal(block)
        self._i = 0

    def normal(self) -> float:
        if self._i == self._block:
            self._buf = self._rng.standard_normal(self._block)
            self._i = 0
        v = self._buf[self._i]
        self._i += 1
        return float(v)

    def normals(self, n: int) -> list[float]:
        """The next n normals (as n calls of normal() would give them)."""
        i = self._i
        if i + n <= self._block:
            self._i = i + n
            return self._buf[i:i + n].tolist()
        return self.block(n).tolist()

    def block(self, n: int) -> np.ndarray:
        """The next n normals as an array, refilling block by block as normal() does."""
        parts, need = [], n
        while need:
            if self._i == self._block:
                self._buf = self._rng.standard_normal(self._block)
                self._i = 0
            take = min(need, self._block - self._i)
            parts.append(self._buf[self._i:self._i + take])
            self._i += take
            need -= take
        return np.concatenate(parts) if parts else np.empty(0)


class SensorNoise:
    """Per-run noise state: the streams and the constant biases drawn from them at start."""

    def __init__(self, seed: int, spec: Sensors, enabled: bool = True, mru: MruParams | None = None,
                 control_dt_s: float = 0.005):
        self.enabled = enabled
        self.spec = spec
        self.streams = {name: NoiseStream(seed, name) for name in SOURCES}
        bias = self.streams
        self.gyro_bias = spec.gyro_bias_sigma_radps * bias["imu_gyro"].normal() if enabled else 0.0
        self.accel_bias = (
            (spec.accel_bias_sigma_mps2 * bias["imu_accel"].normal(), spec.accel_bias_sigma_mps2 * bias["imu_accel"].normal())
            if enabled else (0.0, 0.0)
        )
        # The MRU (its bias drawn here, from its own stream), or None: the deck is read from the legs.
        self.mru = MruModel(mru, control_dt_s, self.streams["mru"] if enabled else None) if mru is not None else None
        self.faults = None  # a scenario's planned sensor faults (hil.plant.faults.SensorFaults), applied last

    def draw(self, source: str, sigma: float) -> float:
        return sigma * self.streams[source].normal() if self.enabled else 0.0

    def draws(self, source: str, sigma: float, n: int) -> list[float]:
        """n draws of one source at once (the same numbers as n calls of draw)."""
        return [sigma * v for v in self.streams[source].normals(n)] if self.enabled else [0.0] * n


class Measurement(NamedTuple):
    t_s: float
    encoder_counts: tuple[int, int]
    joint_angles_rad: tuple[float, float]
    telescope_m: float
    gyro_radps: float
    specific_force_mps2: tuple[float, float]  # tangential, along the rod (toward P), pendulum IMU
    piston_pressure_Pa: tuple[float, float, float]
    leg_lengths_m: tuple[float, ...]  # platform leg-length feedback (6)
    mru: tuple[float, ...]  # 6: the MRU's reading at its point (hil.plant.mru.MruReading); NaN without an MRU


def sense(
    params: np.ndarray,
    spec: Sensors,
    noise: SensorNoise,
    t_s: float,
    x: np.ndarray,
    u_applied: np.ndarray,
    load_holding_open: bool,
    heave_m: float,
    heave_accel_mps2: float,
    leg_lengths_m: tuple[float, ...],
    dt_s: float,
    tilt: DeckMotion = LEVEL,
    deck_truth: DeckTruth | None = None,
) -> Measurement:
    """The sensors at state x; the pendulum IMU feels the absolute motion (heave and the deck's `tilt`); the MRU
    (if any) reads `deck_truth`, the deck's in-plane motion at this period."""
    force = np.empty(2)
    dyn.imu_specific_force(x, u_applied, load_holding_open, base_vector(heave_accel_mps2, tilt), params,
                           spec.imu_distance_m, force)
    f_t, f_r = force.tolist()
    p0, p1, p2 = noise.draws("pressure", spec.pressure_noise_Pa, 3)
    a0, a1 = noise.draws("imu_accel", spec.accel_noise_mps2, 2)
    counts, joints, telescope, gyro, force, pressures = readings(
        x.tolist(), f_t, f_r, spec.encoder_counts_per_rev / (2.0 * math.pi), spec.telescope_resolution_m,
        noise.draw("telescope_pot", spec.telescope_noise_m), p0, p1, p2,
        noise.gyro_bias, noise.draw("imu_gyro", spec.gyro_noise_radps), noise.accel_bias[0], noise.accel_bias[1], a0, a1)
    legs = tuple(map(operator.add, leg_lengths_m, noise.draws("leg_length", spec.leg_length_noise_m, len(leg_lengths_m))))
    mru = tuple(noise.mru.sample(deck_truth)) if noise.mru is not None and deck_truth is not None else NAN_READING
    # Positional, in Measurement's field order (keywords cost ~1 us here).
    m = Measurement(t_s, counts, joints, telescope, gyro, force, pressures, legs, mru)
    return noise.faults.apply(m) if noise.faults else m


@register_jitable
def readings(x, f_t, f_r, counts_per_rad, telescope_resolution_m, telescope_draw, pressure_draw0, pressure_draw1,
             pressure_draw2, gyro_bias, gyro_draw, accel_bias0, accel_bias1, accel_draw0, accel_draw1):
    """The crane's readings at state x from the IMU's specific force and the noise drawn for them.

    (encoder counts, joint angles, telescope, gyro, specific force, piston pressures); numba compiles it
    for hil.sim.compiled, Python runs it for sense: one implementation."""
    c0 = int(math.floor(x[dyn.Q] * counts_per_rad + 0.5))
    c1 = int(math.floor(x[dyn.Q + 1] * counts_per_rad + 0.5))
    res = telescope_resolution_m
    telescope = math.floor((x[dyn.Q + 2] + telescope_draw) / res + 0.5) * res
    pressures = (x[dyn.PRESSURE] + pressure_draw0, x[dyn.PRESSURE + 1] + pressure_draw1,
                 x[dyn.PRESSURE + 2] + pressure_draw2)
    gyro = x[dyn.QD + 3] + gyro_bias + gyro_draw
    force = (f_t + accel_bias0 + accel_draw0, f_r + accel_bias1 + accel_draw1)
    return (c0, c1), (c0 / counts_per_rad, c1 / counts_per_rad), telescope, gyro, force, pressures
