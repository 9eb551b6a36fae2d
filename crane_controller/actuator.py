"""Actuator layer of Fig. 4: valve feed-forward D(p) of eqs. (19)-(20) and a joint PID.

The PID acts on the joint position error e = q_ref - q, where q_ref integrates the joint
velocity reference (reset to the measured q on arm); its output is a joint-velocity correction
added before C(q) and D(p), so feed-forward does the work and the PID removes what is left
(valve flow error, leakage, friction).

Friction feed-forward: in steady motion a flow-metering valve needs no extra opening for the
cylinders' friction (the measured piston pressure in (19) already carries it), but whenever the
friction force changes, above all as a cylinder leaves rest and its Coulomb friction builds up
over the smoothing band, the piston chamber must be compressed to the new pressure before the
piston follows; that oil is missing from the motion and the tool lags, then the PID overshoots.
`friction_compression_velocity` is that oil as a piston velocity, from the change of the nominal
friction F = Fc tanh(v / v_s) + Fv v (`friction_force`) at the commanded cylinder velocity over one
control period. F is smooth through v = 0 (the tanh band, v_s = 10-20 mm/s on the reference rig), so
the term does not chatter; inside the band it adds at most V Fc / (beta A_p^2 v_s dt), about 1.3x, of a
change of the commanded velocity (cylinder 1 of the reference rig), and nothing outside it.
"""
from __future__ import annotations

from math import sqrt, tanh
from typing import NamedTuple

from .model import HydraulicModel


def valve_feedforward(hyd: HydraulicModel, i: int, cylinder_velocity_mps: float, piston_pressure_Pa: float) -> float:
    """Spool command for a cylinder velocity, eq. (19) with the drop of eq. (18).

    Supply is on the rod side; the valve meters the piston side: extending fills it from
    supply (drop p_s - p), retracting drains it to tank (drop p).
    """
    if cylinder_velocity_mps >= 0.0:
        drop = hyd.supply_pressure_Pa - piston_pressure_Pa
    else:
        drop = piston_pressure_Pa
    drop = max(abs(drop), hyd.min_drop_Pa)
    return (
        hyd.piston_area_m2[i] * cylinder_velocity_mps / hyd.valve_nominal_flow_m3ps[i]
        * sqrt(hyd.valve_nominal_drop_Pa / drop)
    )


def nominal_flow(hyd: HydraulicModel, i: int, spool: float, piston_pressure_Pa: float) -> float:
    """The orifice law (17)-(18) with the controller's nominal parameters (m^3/s into the piston side)."""
    drop = hyd.supply_pressure_Pa - piston_pressure_Pa if spool >= 0.0 else piston_pressure_Pa
    sign = 1.0 if drop >= 0.0 else -1.0
    return hyd.valve_nominal_flow_m3ps[i] * spool * sign * sqrt(abs(drop) / hyd.valve_nominal_drop_Pa)


def friction_force(hyd: HydraulicModel, i: int, cylinder_velocity_mps: float) -> float:
    """Nominal friction force (N) opposing a cylinder moving at v: Coulomb in a tanh band of v_s, plus viscous."""
    return (hyd.coulomb_friction_N[i] * tanh(cylinder_velocity_mps / hyd.friction_smoothing_mps[i])
            + hyd.viscous_friction_Nspm[i] * cylinder_velocity_mps)


def friction_compression_velocity(hyd: HydraulicModel, i: int, extension_m: float, friction_change_N: float,
                                  dt_s: float) -> float:
    """Piston velocity (m/s) equivalent of the oil that compresses the piston chamber by the friction's change.

    The friction pressure changes by dF / A_p; the chamber V = V_0 + A_p x takes (V / beta) dF / A_p of oil
    for it, here over dt. Summed over a motion it is (V / beta) (F(v_end) - F(v_start)) / A_p exactly.
    """
    area = hyd.piston_area_m2[i]
    volume = hyd.dead_volume_m3[i] + area * (extension_m if extension_m > 0.0 else 0.0)
    return volume / (hyd.bulk_modulus_Pa * area) * friction_change_N / area / dt_s


class JointPidGains(NamedTuple):
    kp_per_s: float  # joint velocity per unit position error
    ki_per_s2: float
    kd: float  # on the error's rate (dimensionless)
    integral_limit: float  # |integral of e| cap (rad*s or m*s): anti-windup


class JointPidState(NamedTuple):
    q_ref: tuple[float, float, float]
    integral: tuple[float, float, float]
    previous_error: tuple[float, float, float]


def pid_reset(q: tuple[float, float, float]) -> JointPidState:
    return JointPidState(q_ref=q, integral=(0.0, 0.0, 0.0), previous_error=(0.0, 0.0, 0.0))


def pid_correction(
    gains: JointPidGains, state: JointPidState, q: tuple[float, float, float], dt_s: float
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Joint-velocity correction and the integral after this step (not yet committed)."""
    lim = gains.integral_limit
    kp, ki, kd_dt = gains.kp_per_s, gains.ki_per_s2, gains.kd / dt_s
    out = [0.0, 0.0, 0.0]
    integral = [0.0, 0.0, 0.0]
    for i in range(3):
        e = state.q_ref[i] - q[i]
        acc = state.integral[i] + e * dt_s
        acc = lim if acc > lim else (-lim if acc < -lim else acc)
        integral[i] = acc
        out[i] = kp * e + ki * acc + kd_dt * (e - state.previous_error[i])
    return (out[0], out[1], out[2]), (integral[0], integral[1], integral[2])
