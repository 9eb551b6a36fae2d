"""Actuator layer: valve feed-forward (19) with the drops of (18), the orifice law (17), C(q), PID."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from crane_controller.actuator import (
    JointPidGains,
    friction_compression_velocity,
    friction_force,
    nominal_flow,
    pid_correction,
    pid_reset,
    valve_feedforward,
)
from crane_controller.cylinders import (
    cylinder_arms,
    cylinder_extensions,
    cylinder_length,
    joint_angle_from_length,
    moment_arm,
)
from hil.plant.params import load_rig
from hil.scenario.build import nominal_model

MODEL = nominal_model(load_rig())
HYD = MODEL.hydraulics
GEOM = MODEL.geometry
PS = HYD.supply_pressure_Pa
FAST = settings(max_examples=200, deadline=None)


def test_reference_hydraulics_are_the_documented_numbers():
    assert PS == pytest.approx(160e5)
    assert HYD.valve_nominal_drop_Pa == pytest.approx(35e5)
    assert HYD.valve_nominal_flow_m3ps == pytest.approx((20e-3 / 60.0,) * 3)


# --- feed-forward inverts the nominal orifice ---


@FAST
@given(st.integers(0, 2), st.floats(-0.5, 0.5), st.floats(0.0, 1.0, exclude_min=True, exclude_max=True))
def test_feedforward_inverts_the_nominal_orifice_flow(i, v, p_frac):
    p = p_frac * PS
    drop = PS - p if v >= 0.0 else p
    assume(drop > HYD.min_drop_Pa)
    u = valve_feedforward(HYD, i, v, p)
    assert nominal_flow(HYD, i, u, p) == pytest.approx(HYD.piston_area_m2[i] * v, rel=1e-12, abs=1e-18)
    assert math.copysign(1.0, u) == math.copysign(1.0, v) or v == 0.0


@pytest.mark.parametrize("i", [0, 1, 2])
def test_extending_meters_supply_minus_piston_pressure(i):
    a, qn, dpn = HYD.piston_area_m2[i], HYD.valve_nominal_flow_m3ps[i], HYD.valve_nominal_drop_Pa
    p = 60e5
    v = 0.05
    u = valve_feedforward(HYD, i, v, p)
    assert u == pytest.approx(a * v / qn * math.sqrt(dpn / (PS - p)), rel=1e-14)
    # a higher piston pressure leaves less drop: extending needs more spool
    assert valve_feedforward(HYD, i, v, 120e5) > u


@pytest.mark.parametrize("i", [0, 1, 2])
def test_retracting_meters_the_piston_pressure_to_tank(i):
    a, qn, dpn = HYD.piston_area_m2[i], HYD.valve_nominal_flow_m3ps[i], HYD.valve_nominal_drop_Pa
    p = 60e5
    v = -0.05
    u = valve_feedforward(HYD, i, v, p)
    assert u == pytest.approx(a * v / qn * math.sqrt(dpn / p), rel=1e-14)
    assert u < 0.0
    # a higher piston pressure drains faster: retracting needs less spool
    assert abs(valve_feedforward(HYD, i, v, 120e5)) < abs(u)


def test_full_spool_at_nominal_drop_gives_nominal_flow():
    p = PS - HYD.valve_nominal_drop_Pa
    assert nominal_flow(HYD, 0, 1.0, p) == pytest.approx(HYD.valve_nominal_flow_m3ps[0], rel=1e-14)
    assert nominal_flow(HYD, 0, -1.0, HYD.valve_nominal_drop_Pa) == pytest.approx(-HYD.valve_nominal_flow_m3ps[0])
    assert nominal_flow(HYD, 0, 0.0, 80e5) == 0.0
    assert valve_feedforward(HYD, 0, 0.0, 80e5) == 0.0


def test_nominal_flow_reverses_against_an_adverse_drop():
    # piston above supply: an opened valve (u > 0) lets oil flow back out (eq. 17's sign(dp))
    assert nominal_flow(HYD, 0, 0.5, PS + 10e5) < 0.0


@pytest.mark.parametrize(("v", "p"), [(0.05, PS), (0.05, PS - 1e4), (-0.05, 0.0), (-0.05, 1e3)])
def test_feedforward_is_bounded_by_the_drop_floor(v, p):
    a, qn, dpn = HYD.piston_area_m2[0], HYD.valve_nominal_flow_m3ps[0], HYD.valve_nominal_drop_Pa
    u = valve_feedforward(HYD, 0, v, p)
    assert math.isfinite(u)
    assert u == pytest.approx(a * v / qn * math.sqrt(dpn / HYD.min_drop_Pa), rel=1e-14)


# --- C(q): cylinder length and moment arm ---


def mounts():
    return [(GEOM.cylinder1, 0), (GEOM.cylinder2, 1)]


@pytest.mark.parametrize(("mount", "joint"), mounts(), ids=["cyl1", "cyl2"])
@FAST
@given(frac=st.floats(0.0, 1.0))
def test_moment_arm_equals_finite_difference_of_cylinder_length(mount, joint, frac):
    q = GEOM.q_min[joint] + frac * (GEOM.q_max[joint] - GEOM.q_min[joint])
    h = 1e-6
    fd = (cylinder_length(mount, q + h) - cylinder_length(mount, q - h)) / (2 * h)
    assert moment_arm(mount, q) == pytest.approx(fd, rel=1e-6, abs=1e-9)
    assert moment_arm(mount, q) > 0.0  # extending the cylinder raises the joint over its whole range


@pytest.mark.parametrize(("mount", "joint"), mounts(), ids=["cyl1", "cyl2"])
@FAST
@given(frac=st.floats(0.0, 1.0))
def test_joint_angle_from_length_inverts_cylinder_length(mount, joint, frac):
    q = GEOM.q_min[joint] + frac * (GEOM.q_max[joint] - GEOM.q_min[joint])
    assert joint_angle_from_length(mount, cylinder_length(mount, q)) == pytest.approx(q, abs=1e-9)


def test_cylinder_length_law_of_cosines_at_hand_angles():
    m = GEOM.cylinder1
    q = math.pi / 2 - m.phi_rad  # included angle 90 deg
    assert cylinder_length(m, q) == pytest.approx(math.hypot(m.a_m, m.b_m), rel=1e-14)
    assert moment_arm(m, q) == pytest.approx(m.a_m * m.b_m / math.hypot(m.a_m, m.b_m), rel=1e-14)


def test_cylinder_arms_and_extensions():
    q = (1.0, 0.7, 0.3)
    assert cylinder_arms(GEOM, q[0], q[1]) == (moment_arm(GEOM.cylinder1, q[0]), moment_arm(GEOM.cylinder2, q[1]), 1.0)
    assert cylinder_extensions(GEOM, GEOM.q_min) == pytest.approx((0.0, 0.0, 0.0), abs=1e-15)
    ext = cylinder_extensions(GEOM, q)
    assert all(e > 0.0 for e in ext)
    assert ext[2] == pytest.approx(0.3)


def test_plant_cylinder_kinematics_agree_with_the_controllers_c_of_q():
    from hil.plant import dynamics as dyn
    from hil.plant.model import PlantParams, pack

    params = pack(PlantParams(load_rig()))
    x = np.zeros(dyn.N_STATE)
    x[dyn.Q:dyn.Q + 3] = (1.1, 0.6, 0.2)
    x[dyn.QD:dyn.QD + 3] = (0.1, -0.2, 0.05)
    out = np.empty((3, 3))
    dyn.cylinder_kinematics(x, params, out)
    arms = cylinder_arms(GEOM, 1.1, 0.6)
    np.testing.assert_allclose(out[:, 0], arms, rtol=1e-14)
    np.testing.assert_allclose(out[:, 1], cylinder_extensions(GEOM, (1.1, 0.6, 0.2)), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(out[:, 2], np.array(arms) * [0.1, -0.2, 0.05], rtol=1e-14)


# --- joint PID on the position error of the integrated reference ---


GAINS = JointPidGains(kp_per_s=8.0, ki_per_s2=10.0, kd=0.0, integral_limit=0.05)


def test_pid_is_silent_at_its_reset_point():
    st0 = pid_reset((1.0, 0.5, 0.2))
    out, integral = pid_correction(GAINS, st0, (1.0, 0.5, 0.2), 0.005)
    assert out == (0.0, 0.0, 0.0)
    assert integral == (0.0, 0.0, 0.0)


def test_pid_proportional_integral_and_derivative_terms():
    gains = JointPidGains(2.0, 3.0, 0.5, 10.0)
    st0 = pid_reset((1.0, 1.0, 1.0))._replace(integral=(0.1, 0.0, -0.1), previous_error=(0.0, 0.01, 0.0))
    dt = 0.01
    out, integral = pid_correction(gains, st0, (0.9, 1.0, 1.2), dt)  # errors 0.1, 0, -0.2
    e = (0.1, 0.0, -0.2)
    assert integral == pytest.approx((0.1 + 0.1 * dt, 0.0, -0.1 - 0.2 * dt))
    for i in range(3):
        expected = 2.0 * e[i] + 3.0 * integral[i] + 0.5 * (e[i] - st0.previous_error[i]) / dt
        assert out[i] == pytest.approx(expected)
    # the correction opposes the error's sign (q below reference -> positive velocity)
    assert out[0] > 0.0 and out[2] < 0.0


def test_pid_integral_is_clamped():
    st0 = pid_reset((0.0, 0.0, 0.0))._replace(integral=(0.049, -0.049, 0.0))
    _, integral = pid_correction(GAINS, st0, (-1.0, 1.0, 0.0), 0.01)
    assert integral == pytest.approx((GAINS.integral_limit, -GAINS.integral_limit, 0.0))


# --- friction feed-forward: the oil that compresses the chamber to the nominal friction pressure ---


def test_nominal_model_carries_the_rigs_friction_figures():
    rig = load_rig()
    assert HYD.coulomb_friction_N == tuple(rig.cylinders.coulomb_friction_N)
    assert HYD.viscous_friction_Nspm == tuple(rig.cylinders.viscous_friction_Nspm)
    assert HYD.friction_smoothing_mps == tuple(rig.cylinders.friction_smoothing_mps)
    assert HYD.dead_volume_m3 == tuple(rig.cylinders.dead_volume_m3)
    assert HYD.bulk_modulus_Pa == rig.hydraulics.bulk_modulus_Pa


@FAST
@given(st.integers(0, 2), st.floats(-0.3, 0.3))
def test_nominal_friction_is_the_plants_law_at_the_rigs_figures(i, v):
    from hil.plant import dynamics as dyn
    from hil.plant.model import PlantParams

    p = PlantParams(load_rig(), 1.0, 1.0).packed()
    plant = p[dyn.FC0 + i] * math.tanh(v / p[dyn.VS0 + i]) + p[dyn.FV0 + i] * v
    assert friction_force(HYD, i, v) == pytest.approx(plant, rel=1e-12, abs=1e-9)


@FAST
@given(st.integers(0, 2), st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(0.0, 0.5))
def test_compression_velocity_is_the_oil_for_the_friction_pressures_change(i, v_from, v_to, ext):
    """A_p v_extra dt = (V / beta) dF / A_p: the chamber's compression by the nominal friction pressure's change."""
    dt = 0.005
    area = HYD.piston_area_m2[i]
    volume = HYD.dead_volume_m3[i] + area * ext
    change = friction_force(HYD, i, v_to) - friction_force(HYD, i, v_from)
    oil = area * friction_compression_velocity(HYD, i, ext, change, dt) * dt
    assert oil == pytest.approx(volume / HYD.bulk_modulus_Pa * change / area, rel=1e-12, abs=1e-21)
    assert math.copysign(1.0, oil) == math.copysign(1.0, v_to - v_from) or oil == 0.0  # faster: more oil


def _command_at(k: int, n: int, v_end: float) -> float:
    """A smooth start from rest to v_end over n periods (septic smoothstep)."""
    u = min(k / n, 1.0)
    return v_end * u**4 * (35.0 - 84.0 * u + 70.0 * u * u - 20.0 * u**3)


@pytest.mark.parametrize("i", [0, 1, 2])
@pytest.mark.parametrize("v_end", [0.05, -0.03, 0.2])
def test_a_cylinder_leaving_rest_gets_the_oil_its_friction_pressure_needs(i, v_end):
    """Period by period, as the controller adds it: over a start from rest the extra oil is the chamber's
    compression to F(v_end) / A_p, and at constant velocity after it the feed-forward adds nothing."""
    ext, dt, n = 0.1, 0.005, 40  # a 0.2 s start
    area = HYD.piston_area_m2[i]
    oil, last = 0.0, friction_force(HYD, i, 0.0)
    extra = []
    for k in range(1, n + 20):
        f = friction_force(HYD, i, _command_at(k, n, v_end))
        extra.append(friction_compression_velocity(HYD, i, ext, f - last, dt))
        oil += area * extra[-1] * dt
        last = f
    volume = HYD.dead_volume_m3[i] + area * ext
    assert oil == pytest.approx(volume / HYD.bulk_modulus_Pa * friction_force(HYD, i, v_end) / area, rel=1e-9)
    assert extra[-1] == 0.0
    # Driven at v_end, the plant's piston pressure settles to load + F / A_p: the valve law at that pressure
    # (what the controller measures) gives exactly the flow A_p v_end, with no friction term.
    p = 80e5 + friction_force(HYD, i, v_end) / area
    assert nominal_flow(HYD, i, valve_feedforward(HYD, i, v_end, p), p) == pytest.approx(area * v_end, rel=1e-12)


@FAST
@given(st.integers(0, 2), st.floats(-0.05, 0.05), st.floats(-1e-4, 1e-4))
def test_compression_velocity_is_continuous_through_zero_velocity(i, v, dv):
    """F is smooth through v = 0 (the tanh band): a small change of the command, reversal included, adds a
    small term, bounded by V (Fc / v_s + Fv) |dv| / (beta A_p^2 dt). No jump, so no chatter."""
    dt, ext = 0.005, 0.1
    area = HYD.piston_area_m2[i]
    change = friction_force(HYD, i, v + dv) - friction_force(HYD, i, v)
    bound = ((HYD.dead_volume_m3[i] + area * ext) / (HYD.bulk_modulus_Pa * area * area * dt)
             * (HYD.coulomb_friction_N[i] / HYD.friction_smoothing_mps[i] + HYD.viscous_friction_Nspm[i]))
    assert abs(friction_compression_velocity(HYD, i, ext, change, dt)) <= bound * abs(dv) * (1.0 + 1e-6) + 1e-15
    assert bound < 2.0  # near rest at most ~1.2-2x of a change of the commanded velocity (reference rig)


def test_no_friction_in_the_model_means_no_feed_forward():
    bare = dataclasses.replace(HYD, coulomb_friction_N=(0.0, 0.0, 0.0), viscous_friction_Nspm=(0.0, 0.0, 0.0))
    assert all(friction_force(bare, i, 0.01) == 0.0 for i in range(3))
    assert all(friction_compression_velocity(bare, i, 0.1, 0.0, 0.005) == 0.0 for i in range(3))
