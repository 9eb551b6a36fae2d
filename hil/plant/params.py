"""Typed view of the rig parameter file (hil/params/reference_rig.toml), all SI."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

Vec3 = tuple[float, float, float]
POSITIVE = {"min": 0.0}


@dataclass(frozen=True)
class CylinderMount:
    a_m: float = field(metadata=POSITIVE)
    b_m: float = field(metadata=POSITIVE)
    phi_rad: float


@dataclass(frozen=True)
class Geometry:
    link1_length_m: float = field(metadata=POSITIVE)
    link2_length_m: float = field(metadata=POSITIVE)
    q_min: Vec3
    q_max: Vec3
    cylinder1: CylinderMount
    cylinder2: CylinderMount
    # Joint 1 from the platform's rotation centre (its anchor centroid), deck axes (x1 out, x2 up), m
    base_offset_m: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self):
        for i, (lo, hi) in enumerate(zip(self.q_min, self.q_max)):
            if not lo < hi:
                raise ValueError(f"q_min[{i}] = {lo} must be below q_max[{i}] = {hi}")


@dataclass(frozen=True)
class Links:
    link1_mass_kg: float = field(metadata=POSITIVE)
    link1_com_m: float
    link1_inertia_kgm2: float = field(metadata=POSITIVE)
    link2_mass_kg: float = field(metadata=POSITIVE)
    link2_com_m: float
    link2_inertia_kgm2: float = field(metadata=POSITIVE)
    link3_mass_kg: float = field(metadata=POSITIVE)
    link3_com_offset_m: float
    link3_inertia_kgm2: float = field(metadata=POSITIVE)


@dataclass(frozen=True)
class Payload:
    com_distance_m: float = field(metadata={"min": 1e-3})
    mass_kg: float = field(metadata={"min": 1e-6})
    inertia_com_kgm2: float = field(metadata=POSITIVE)
    damping_Nms: float = field(metadata=POSITIVE)


@dataclass(frozen=True)
class Hydraulics:
    supply_pressure_Pa: float = field(metadata={"min": 1e5})
    bulk_modulus_Pa: float = field(metadata={"min": 1e6})
    tank_pressure_Pa: float = field(metadata=POSITIVE)
    laminar_region_Pa: float = field(metadata={"min": 1.0})


@dataclass(frozen=True)
class Valves:
    nominal_flow_m3ps: float = field(metadata={"min": 0.0})
    nominal_drop_Pa: float = field(metadata={"min": 1.0})
    spool_natural_freq_hz: float = field(metadata={"min": 0.1})
    spool_damping: float = field(metadata={"min": 0.0})
    null_leakage_m3psPa: float = field(metadata=POSITIVE)


@dataclass(frozen=True)
class Cylinders:
    piston_area_m2: Vec3
    rod_side_area_m2: Vec3
    dead_volume_m3: Vec3
    coulomb_friction_N: Vec3
    viscous_friction_Nspm: Vec3
    friction_smoothing_mps: Vec3
    end_stop_stiffness_Npm: Vec3
    end_stop_damping_Nspm: Vec3


@dataclass(frozen=True)
class Sensors:
    encoder_counts_per_rev: int = field(metadata={"min": 1})
    telescope_noise_m: float = field(metadata=POSITIVE)
    telescope_resolution_m: float = field(metadata=POSITIVE)
    imu_distance_m: float = field(metadata=POSITIVE)
    gyro_noise_radps: float = field(metadata=POSITIVE)
    gyro_bias_sigma_radps: float = field(metadata=POSITIVE)
    accel_noise_mps2: float = field(metadata=POSITIVE)
    accel_bias_sigma_mps2: float = field(metadata=POSITIVE)
    pressure_noise_Pa: float = field(metadata=POSITIVE)
    leg_length_noise_m: float = field(metadata=POSITIVE)


@dataclass(frozen=True)
class MruPreset:
    """One grade of motion reference unit, at full (ship) scale except its timing (see [mru] in the rig file)."""

    angle_noise_deg: float = field(metadata=POSITIVE)  # roll/pitch error, white per output, 1 sigma
    angle_bias_sigma_deg: float = field(metadata=POSITIVE)  # constant roll/pitch bias, drawn once per run
    rate_noise_degps: float = field(metadata=POSITIVE)  # pitch-rate error, white per output, 1 sigma
    heave_noise_m: float = field(metadata=POSITIVE)  # heave (and surge) error: X m ...
    heave_noise_fraction: float = field(metadata={"min": 0.0, "max": 1.0})  # ... or Y of the amplitude, the larger
    heave_error_time_constant_s: float = field(metadata={"min": 1e-3})  # the heave error is slow (Gauss-Markov)
    heave_corner_period_s: float = field(metadata={"min": 1e-3})  # 2nd-order Butterworth high-pass of heave, surge
    output_period_s: float = field(metadata={"min": 1e-6})  # at the rig: a whole number of control periods
    latency_s: float = field(metadata={"min": 0.0})  # at the rig: a whole number of control periods


@dataclass(frozen=True)
class Mru:
    """The simulated MRU (hil.plant.mru): where it sits, how it scales, its presets."""

    froude_scale: float = field(metadata={"min": 1.0})  # full scale / rig: lengths / s, times / sqrt(s)
    lever_arm_m: tuple[float, float]  # the MRU from joint 1, deck axes (x1 out, x2 up), rig scale
    heave_rms_window_s: float = field(metadata={"min": 1e-3})  # full scale: the running RMS the % refers to
    high_grade: MruPreset
    mid_grade: MruPreset


@dataclass(frozen=True)
class TargetSensorPreset:
    """One relative-position sensor of ship to ship, at full (ship) scale except its timing ([target_sensor])."""

    position_noise_horizontal_m: float = field(metadata=POSITIVE)  # white per output, 1 sigma
    position_noise_vertical_m: float = field(metadata=POSITIVE)
    position_bias_sigma_m: float = field(metadata=POSITIVE)  # constant per axis, drawn once per run
    velocity_noise_mps: float = field(metadata=POSITIVE)  # white per output, 1 sigma, each axis
    output_period_s: float = field(metadata={"min": 1e-6})  # at the rig: a whole number of control periods
    latency_s: float = field(metadata={"min": 0.0})  # at the rig: a whole number of control periods


@dataclass(frozen=True)
class TargetSensor:
    """The sensor that measures ship to ship's followed point (hil.plant.relative_sensor): scale, presets."""

    froude_scale: float = field(metadata={"min": 1.0})  # full scale / rig: lengths / s, times / sqrt(s)
    laser_tracker: TargetSensorPreset
    rel_dgps: TargetSensorPreset


@dataclass(frozen=True)
class Timing:
    plant_rate_hz: float = field(metadata={"min": 1.0})
    control_rate_hz: float = field(metadata={"min": 1.0})

    def __post_init__(self):
        ratio = self.plant_rate_hz / self.control_rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(
                f"plant_rate_hz ({self.plant_rate_hz}) must be a whole multiple of control_rate_hz ({self.control_rate_hz})"
            )

    @property
    def substeps(self) -> int:
        return int(round(self.plant_rate_hz / self.control_rate_hz))


@dataclass(frozen=True)
class Rig:
    geometry: Geometry
    links: Links
    payload: Payload
    hydraulics: Hydraulics
    valves: Valves
    cylinders: Cylinders
    sensors: Sensors
    timing: Timing
    mru: Mru | None = None  # [mru]: needed by platform.motion_source = "mru"
    target_sensor: TargetSensor | None = None  # [target_sensor]: needed by a [target] sensor other than "truth"


REFERENCE_RIG_FILE = Path(__file__).resolve().parent.parent / "params" / "reference_rig.toml"


def load_rig(path: Path | str = REFERENCE_RIG_FILE, patch: dict | None = None, patch_source: str | None = None) -> Rig:
    """The rig file as a Rig, with an optional patch (a scenario's [rig] table) merged on top."""
    from hil.config import load_toml_file, load_typed, merge

    data = load_toml_file(path)
    if patch:
        data = merge(data, patch, patch_source=patch_source)
    return load_typed(Rig, data, source=str(path))
