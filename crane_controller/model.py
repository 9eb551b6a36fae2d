"""The controller's own nominal model of the crane (never the plant's true parameters).

Frames (written once, used everywhere): local frame L at joint 1 on the platform, x1
horizontal outward, x2 up. q1 is link 1's angle from x1, q2 the fold of link 2 relative to
link 1 (link 2 points at q1 - q2), q3 the telescope extension, q4 the payload's absolute angle
from the gravity vertical, positive toward +x1: C = P + Lc [sin q4, -cos q4].
"""
from __future__ import annotations

from dataclasses import dataclass

GRAVITY_MPS2 = 9.81


@dataclass(frozen=True)
class RevoluteCylinderMount:
    """A cylinder between points at a_m and b_m from a joint; included angle q + phi_rad."""

    a_m: float
    b_m: float
    phi_rad: float


@dataclass(frozen=True)
class CraneGeometry:
    link1_length_m: float
    link2_length_m: float
    q_min: tuple[float, float, float]  # rad, rad, m (y^L of eq. 14)
    q_max: tuple[float, float, float]  # rad, rad, m (y^U)
    cylinder1: RevoluteCylinderMount
    cylinder2: RevoluteCylinderMount
    base_offset_m: tuple[float, float] = (0.0, 0.0)  # r0: joint 1 from the deck's rotation centre, deck axes


@dataclass(frozen=True)
class PayloadModel:
    com_distance_m: float  # Lc
    mass_kg: float  # m_C
    inertia_com_kgm2: float  # J_C
    damping_Nms: float  # b

    @property
    def inertia_pivot_kgm2(self) -> float:
        """J_P = J_C + m Lc^2 (parallel axis)."""
        return self.inertia_com_kgm2 + self.mass_kg * self.com_distance_m**2


@dataclass(frozen=True)
class HydraulicModel:
    supply_pressure_Pa: float
    valve_nominal_flow_m3ps: tuple[float, float, float]  # Q_N per valve
    valve_nominal_drop_Pa: float  # Delta p_N per metering edge
    piston_area_m2: tuple[float, float, float]  # A_i in eq. 16
    min_drop_Pa: float = 5.0e5  # feed-forward floor: eq. 19 divides by sqrt(|dp|)
    spool_natural_freq_hz: float = 15.0  # the servo valves' 2nd-order spool lag (datasheet figures)
    spool_damping: float = 0.7
    # Nominal cylinder friction, as the rig file describes it: F = Fc tanh(v / v_s) + Fv v (N, v in m/s).
    # The friction feed-forward supplies the oil that compresses the piston chamber as this force changes.
    bulk_modulus_Pa: float = 1.0e9  # oil with hoses
    dead_volume_m3: tuple[float, float, float] = (0.0, 0.0, 0.0)  # piston side at zero extension
    coulomb_friction_N: tuple[float, float, float] = (0.0, 0.0, 0.0)  # Fc (0: no friction feed-forward)
    viscous_friction_Nspm: tuple[float, float, float] = (0.0, 0.0, 0.0)  # Fv
    friction_smoothing_mps: tuple[float, float, float] = (0.01, 0.01, 0.01)  # v_s of the tanh band


@dataclass(frozen=True)
class NominalModel:
    geometry: CraneGeometry
    payload: PayloadModel
    hydraulics: HydraulicModel
    imu_distance_m: float  # pendulum IMU from P along the rod
    encoder_counts_per_rev: int
