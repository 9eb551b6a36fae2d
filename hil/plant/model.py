"""The simulated rig as a pure step: (params, state, inputs) -> state, plus its ground truth.

The numba kernel in dynamics.py does the integration; this module names things.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import dynamics as dyn
from .params import Rig


@dataclass(frozen=True)
class PlantParams:
    """The plant's truth: the rig file, perturbed so the controller's nominal model is off."""

    rig: Rig
    valve_flow_scale: float = 1.0  # true Q_N / nominal
    payload_mass_scale: float = 1.0  # true m_C / nominal

    def packed(self) -> np.ndarray:
        return pack(self)


def cylinder_length_m(mount, q_rad: float) -> float:
    """The rig's cylinder length at a joint angle, by the kernel's own formula (not the controller's:
    a geometry error in either model then shows as a difference between them)."""
    return dyn.pin_to_pin_m.py_func(mount.a_m, mount.b_m, q_rad + mount.phi_rad)


def pack(pp: PlantParams) -> np.ndarray:
    r = pp.rig
    g, lk, pl, hy, va, cy = r.geometry, r.links, r.payload, r.hydraulics, r.valves, r.cylinders
    mounts = (g.cylinder1, g.cylinder2)
    lmin = [cylinder_length_m(mounts[i], g.q_min[i]) for i in range(2)]
    stroke = [cylinder_length_m(mounts[i], g.q_max[i]) - lmin[i] for i in range(2)] + [g.q_max[2] - g.q_min[2]]
    values = dict(
        l1=g.link1_length_m, l2=g.link2_length_m,
        qmin0=g.q_min[0], qmin1=g.q_min[1], qmin2=g.q_min[2],
        qmax0=g.q_max[0], qmax1=g.q_max[1], qmax2=g.q_max[2],
        cyl1_a=g.cylinder1.a_m, cyl1_b=g.cylinder1.b_m, cyl1_phi=g.cylinder1.phi_rad,
        cyl2_a=g.cylinder2.a_m, cyl2_b=g.cylinder2.b_m, cyl2_phi=g.cylinder2.phi_rad,
        m1=lk.link1_mass_kg, d1=lk.link1_com_m, i1=lk.link1_inertia_kgm2,
        m2=lk.link2_mass_kg, d2=lk.link2_com_m, i2=lk.link2_inertia_kgm2,
        m3=lk.link3_mass_kg, d3=lk.link3_com_offset_m, i3=lk.link3_inertia_kgm2,
        lc=pl.com_distance_m, mc=pl.mass_kg * pp.payload_mass_scale, jc=pl.inertia_com_kgm2, bp=pl.damping_Nms,
        ps=hy.supply_pressure_Pa, beta=hy.bulk_modulus_Pa, pt=hy.tank_pressure_Pa, plam=hy.laminar_region_Pa,
        qn0=va.nominal_flow_m3ps * pp.valve_flow_scale, qn1=va.nominal_flow_m3ps * pp.valve_flow_scale,
        qn2=va.nominal_flow_m3ps * pp.valve_flow_scale, dpn=va.nominal_drop_Pa,
        wspool=2.0 * math.pi * va.spool_natural_freq_hz, zspool=va.spool_damping, cleak=va.null_leakage_m3psPa,
        lmin0=lmin[0], lmin1=lmin[1], stroke0=stroke[0], stroke1=stroke[1], stroke2=stroke[2],
        bx0=g.base_offset_m[0], by0=g.base_offset_m[1],
    )
    for i in range(3):
        values[f"ap{i}"] = cy.piston_area_m2[i]
        values[f"ar{i}"] = cy.rod_side_area_m2[i]
        values[f"v0{i}"] = cy.dead_volume_m3[i]
        values[f"fc{i}"] = cy.coulomb_friction_N[i]
        values[f"fv{i}"] = cy.viscous_friction_Nspm[i]
        values[f"vs{i}"] = cy.friction_smoothing_mps[i]
        values[f"ks{i}"] = cy.end_stop_stiffness_Npm[i]
        values[f"cs{i}"] = cy.end_stop_damping_Nspm[i]
    missing = set(dyn.PARAM_NAMES) - set(values)
    if missing:
        raise AssertionError(f"unpacked plant parameters: {sorted(missing)}")
    out = np.empty(dyn.N_PARAMS)
    for name, value in values.items():
        out[dyn.P[name]] = value
    return out


class PlantState(NamedTuple):
    t_s: float
    x: np.ndarray  # the 17 integrator states (see dynamics.py); treat as read-only


class DeckMotion(NamedTuple):
    """The deck's motion beyond heave as the planar plant feels it (docs/conventions.md, "Frames")."""

    angle_rad: float = 0.0  # phi: in the crane's plane, positive from x1 toward x2 (= -pitch)
    rate_radps: float = 0.0
    accel_radps2: float = 0.0
    out_of_plane_rad: float = 0.0  # roll: scales in-plane gravity by its cosine, nothing else
    surge_m: float = 0.0  # the platform's x: W's in-plane horizontal
    surge_accel_mps2: float = 0.0


LEVEL = DeckMotion()


def deck_motion(roll_rad: float, pitch_rad: float, pitch_rate_radps: float, pitch_accel_radps2: float,
                surge_m: float = 0.0, surge_accel_mps2: float = 0.0) -> DeckMotion:
    """The crane plane is the platform's x-z plane (x1 = forward): pitch turns it, surge moves it along x1,
    roll tilts it out (sway and yaw move it out of plane: not felt, hil.review.motion reports them).

    Euler-angle rates stand in for the body rate (they coincide near level, pose.py)."""
    return DeckMotion(-pitch_rad, -pitch_rate_radps, -pitch_accel_radps2, roll_rad, surge_m, surge_accel_mps2)


def deck_motion_of_pose(pose, velocity, acceleration) -> DeckMotion:
    """deck_motion of a platform_motion Pose, PoseVelocity, PoseAcceleration."""
    return deck_motion(pose.roll_rad, pose.pitch_rad, velocity.pitch_radps, acceleration.pitch_radps2, pose.x_m,
                       acceleration.x_mps2)


class PlantInputs(NamedTuple):
    u: tuple[float, float, float]  # spool commands actually applied (after the adapter's checks)
    load_holding_open: bool
    heave_accel_start_mps2: float  # platform heave acceleration at the period's start
    heave_accel_end_mps2: float  # ... and at its end (linear in between)
    tilt_start: DeckMotion = LEVEL  # the deck's rotation and surge at the period's start
    tilt_end: DeckMotion = LEVEL  # ... and at its end (linear in between, like the heave acceleration)


def base_vector(heave_accel_mps2: float, tilt: DeckMotion) -> np.ndarray:
    """The kernel's base-motion vector (dynamics.N_BASE)."""
    b = np.empty(dyn.N_BASE)
    b[dyn.B_SURGE_ACCEL] = tilt.surge_accel_mps2
    b[dyn.B_HEAVE_ACCEL] = heave_accel_mps2
    b[dyn.B_ANGLE] = tilt.angle_rad
    b[dyn.B_RATE] = tilt.rate_radps
    b[dyn.B_ACCEL] = tilt.accel_radps2
    b[dyn.B_COS_TILT] = math.cos(tilt.out_of_plane_rad)  # cos(0.0) == 1.0 exactly
    return b


def base_vectors(heave_accel_mps2: np.ndarray, tilt: DeckMotion) -> np.ndarray:
    """base_vector at many instants, rows of an (n, N_BASE) array; `tilt`'s fields are arrays over them."""
    b = np.empty((len(heave_accel_mps2), dyn.N_BASE))
    b[:, dyn.B_SURGE_ACCEL] = tilt.surge_accel_mps2
    b[:, dyn.B_HEAVE_ACCEL] = heave_accel_mps2
    b[:, dyn.B_ANGLE] = tilt.angle_rad
    b[:, dyn.B_RATE] = tilt.rate_radps
    b[:, dyn.B_ACCEL] = tilt.accel_radps2
    b[:, dyn.B_COS_TILT] = [math.cos(v) for v in np.asarray(tilt.out_of_plane_rad).tolist()]  # libm's, as base_vector
    return b


def initial_state(params: np.ndarray, q: tuple[float, float, float, float], t_s: float = 0.0,
                  tilt: DeckMotion = LEVEL) -> PlantState:
    """At rest at q with each piston pressure holding the crane still (the payload released at q4) on a deck
    statically at `tilt`."""
    x = np.zeros(dyn.N_STATE)
    x[dyn.Q:dyn.Q + 4] = q
    ps = params[dyn.P["ps"]]
    base = [ps * params[dyn.P[f"ar{i}"]] / params[dyn.P[f"ap{i}"]] for i in range(3)]
    x[dyn.PRESSURE:dyn.PRESSURE + 3] = base
    u0 = np.zeros(3)
    acc = np.empty(2)
    deck = base_vector(0.0, tilt)

    def joint_accel(pressures):
        x[dyn.PRESSURE:dyn.PRESSURE + 3] = pressures
        return dyn.accelerations_moving(x, u0, True, deck, params, acc)[:3]

    # qdd is affine in the piston pressures: three probes solve for the ones giving qdd = 0.
    a0 = joint_accel(base)
    sens = np.empty((3, 3))
    for i in range(3):
        probe = list(base)
        probe[i] += 1.0e5
        sens[:, i] = (joint_accel(probe) - a0) / 1.0e5
    x[dyn.PRESSURE:dyn.PRESSURE + 3] = np.asarray(base) + np.linalg.solve(sens, -a0)
    return PlantState(t_s, x)


def step(params: np.ndarray, state: PlantState, inp: PlantInputs, dt_s: float, substeps: int) -> PlantState:
    """Advance one control period of dt_s * substeps with the command held."""
    x = state.x.copy()
    u = np.array(inp.u, dtype=np.float64)
    if not dyn.advance_moving(x, u, inp.load_holding_open, base_vector(inp.heave_accel_start_mps2, inp.tilt_start),
                              base_vector(inp.heave_accel_end_mps2, inp.tilt_end), params, dt_s, substeps):
        raise FloatingPointError(f"plant state became non-finite at t={state.t_s + dt_s * substeps:.4f} s: {x}")
    return PlantState(state.t_s + dt_s * substeps, x)


class PlantTruth(NamedTuple):
    q: tuple[float, float, float, float]
    qd: tuple[float, float, float, float]
    tool_local: tuple[float, float]
    tool_global: tuple[float, float]
    payload_global: tuple[float, float]
    spool: tuple[float, float, float]
    p_piston: tuple[float, float, float]
    cylinder_position: tuple[float, float, float]


def truth(params: np.ndarray, state: PlantState, heave_m: float, deck_angle_rad: float = 0.0,
          surge_m: float = 0.0) -> PlantTruth:
    """Ground truth in named fields. Global = R(phi) (local + r0) - r0 + [surge, heave] (W: joint 1 at neutral)."""
    out = np.empty(dyn.N_TRUTH)
    dyn.truth_vector(state.x, params, heave_m, deck_angle_rad, surge_m, out)
    return truth_of_vector(out.tolist())


def truth_of_vector(v: list[float]) -> PlantTruth:
    """PlantTruth of a dynamics.truth_vector (as floats)."""
    # Positional, in PlantTruth's field order: q, qd, tool_local, tool_global, payload_global, spool, p_piston,
    # cylinder_position (keywords cost ~1 us per period).
    return PlantTruth((v[0], v[1], v[2], v[3]), (v[4], v[5], v[6], v[7]), (v[8], v[9]), (v[10], v[11]), (v[12], v[13]),
                      (v[14], v[15], v[16]), (v[17], v[18], v[19]), (v[20], v[21], v[22]))
