"""The simulated plant on a moving deck: heave, surge (the platform's x) and the deck's rotation in the crane's
plane (pitch), and the controller that holds the tool point in W against all three.

Frames (docs/conventions.md): phi = -pitch turns the deck in the crane's plane about the platform's rotation centre,
joint 1 at r0 = geometry.base_offset_m from it; q1..q3 are deck-relative, q4 is the payload's absolute angle from
the gravity vertical.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import platform_motion as pm
from hil.plant import dynamics as dyn
from hil.plant.model import (
    DeckMotion,
    PlantParams,
    base_vector,
    deck_motion,
    initial_state,
    pack,
    truth,
)
from hil.plant.params import load_rig
from hil.scenario.build import build
from hil.scenario.schema import load_scenario
from hil.sim.session import simulate

Q0 = (math.radians(60.0), math.radians(60.0), 0.2)
DT = 5.0e-4


@pytest.fixture(scope="module")
def rig():
    return load_rig()


@pytest.fixture(scope="module")
def params(rig):
    return pack(PlantParams(rig))


@pytest.fixture(scope="module")
def params_at_joint1(rig):
    """The deck turning about joint 1 itself (r0 = 0)."""
    g = dataclasses.replace(rig.geometry, base_offset_m=(0.0, 0.0))
    return pack(PlantParams(dataclasses.replace(rig, geometry=g)))


def rotation(phi: float) -> np.ndarray:
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s], [s, c]])


J90 = np.array([[0.0, -1.0], [1.0, 0.0]])


def test_crane_plane_is_the_platform_x_z_plane_and_phi_is_minus_pitch():
    # positive pitch lowers the bow (+x = x1 outward): the boom tip goes down, so phi < 0
    t = deck_motion(roll_rad=0.01, pitch_rad=0.03, pitch_rate_radps=0.2, pitch_accel_radps2=-0.5)
    assert t == DeckMotion(-0.03, -0.2, 0.5, 0.01)
    p = pm.rotation_matrix(0.0, 0.03, 0.0)
    x1_in_b = np.array([p[0][0], p[1][0], p[2][0]])
    assert x1_in_b[2] < 0.0 and math.atan2(x1_in_b[2], x1_in_b[0]) == pytest.approx(t.angle_rad)


def test_static_tilt_payload_hangs_vertical_and_link_angles_stay(params):
    phi0 = math.radians(3.0)
    tilt = DeckMotion(phi0)
    st = initial_state(params, Q0 + (0.0,), tilt=tilt)  # the cylinders hold the crane on the tilted deck
    base = base_vector(0.0, tilt)
    x = st.x.copy()
    qdd = dyn.accelerations_moving(x, np.zeros(3), False, base, params, np.empty(2))
    assert np.max(np.abs(qdd)) < 1e-9  # q4 = 0 (vertical) is the pendulum's equilibrium on a tilted deck
    dyn.advance_moving(x, np.zeros(3), False, base, base, params, DT, 4000)  # 2 s, load-holding valves shut
    np.testing.assert_allclose(x[dyn.Q:dyn.Q + 3], Q0, atol=1e-9)  # deck-relative link angles unchanged
    assert abs(x[dyn.Q + 3]) < 1e-9
    tr = truth(params, initial_state(params, Q0 + (0.0,)).__class__(2.0, x), 0.0, phi0)
    assert tr.payload_global[0] == pytest.approx(tr.tool_global[0], abs=1e-12)  # straight below P in W
    # the same q4 relative to the deck (hanging perpendicular to it) would swing
    y = st.x.copy()
    y[dyn.Q + 3] = phi0
    assert dyn.accelerations_moving(y, np.zeros(3), False, base, params, np.empty(2))[3] < -1.0


def test_deck_turning_about_joint1_gives_the_payload_the_analytic_forcing(params_at_joint1, rig):
    """Kane's q4 row against eq. (24) with a_P = R (J_L qdd_L) + phi_dd J R p_L - phi_d^2 R p_L."""
    p = params_at_joint1
    x = initial_state(p, Q0 + (0.1,)).x.copy()
    x[dyn.QD + 3] = 0.3
    phi, phid, phidd = 0.04, 0.2, -0.8
    base = base_vector(0.0, DeckMotion(phi, phid, phidd))
    acc = np.empty(2)
    qdd = dyn.accelerations_moving(x, np.zeros(3), False, base, p, acc)
    local = lambda q: np.array(truth(p, initial_state(p, tuple(q) + (0.0,)), 0.0).tool_local)  # noqa: E731
    q = x[dyn.Q:dyn.Q + 3]
    jac = np.column_stack([(local(q + h) - local(q - h)) / 2e-7 for h in np.eye(3) * 1e-7])
    p_l = local(q)
    r = rotation(phi)
    a_p = r @ (jac @ qdd[:3]) + phidd * J90 @ r @ p_l - phid**2 * r @ p_l
    np.testing.assert_allclose(acc, a_p, rtol=1e-6, atol=1e-7)
    pl = rig.payload
    q4, w4 = x[dyn.Q + 3], x[dyn.QD + 3]
    jp = pl.inertia_com_kgm2 + pl.mass_kg * pl.com_distance_m**2
    eq24 = -(pl.damping_Nms * w4 + pl.mass_kg * pl.com_distance_m * (
        dyn.GRAVITY_MPS2 * math.sin(q4) + a_p[1] * math.sin(q4) + a_p[0] * math.cos(q4))) / jp
    assert qdd[3] == pytest.approx(eq24, rel=1e-6)


def reference_pendulum(payload, mass_kg: float, accel_of_t, t_s: float, s: np.ndarray) -> np.ndarray:
    """Eq. (24)'s payload pendulum, the point it hangs from accelerating as accel_of_t(t) (x, z in W): d/dt (q4, w4)."""
    jp = payload.inertia_com_kgm2 + mass_kg * payload.com_distance_m**2
    mlc = mass_kg * payload.com_distance_m
    a = accel_of_t(t_s)
    q4, w4 = s
    return np.array([w4, -(payload.damping_Nms * w4 + mlc * ((dyn.GRAVITY_MPS2 + a[1]) * math.sin(q4)
                                                               + a[0] * math.cos(q4))) / jp])


def rk4_step(f, t_s: float, s: np.ndarray, dt_s: float) -> np.ndarray:
    """One classical Runge-Kutta step of ds/dt = f(t, s): the reference the plant's own integration is held to."""
    k1 = f(t_s, s)
    k2 = f(t_s + dt_s / 2, s + dt_s / 2 * k1)
    k3 = f(t_s + dt_s / 2, s + dt_s / 2 * k2)
    k4 = f(t_s + dt_s, s + dt_s * k3)
    return s + dt_s / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_locked_crane_on_a_rolling_deck_swings_the_payload_as_the_analytic_pendulum(params_at_joint1, rig):
    """Valves shut (the crane is rigid up to the oil), the deck pitches 2 deg at 0.5 Hz about joint 1:
    the plant's q4 follows eq. (24) driven by P turning rigidly with the deck."""
    p = params_at_joint1
    amp, w = math.radians(2.0), 2.0 * math.pi * 0.5
    tilt_at = lambda t: DeckMotion(amp * math.sin(w * t), amp * w * math.cos(w * t), -amp * w * w * math.sin(w * t))  # noqa: E731
    x = initial_state(p, Q0 + (0.0,)).x.copy()
    p_l = np.array(truth(p, initial_state(p, Q0 + (0.0,)), 0.0).tool_local)

    def accel(t):  # P turning rigidly with the deck about joint 1
        tl = tilt_at(t)
        r = rotation(tl.angle_rad)
        return tl.accel_radps2 * J90 @ r @ p_l - tl.rate_radps**2 * r @ p_l

    pendulum = lambda t, s: reference_pendulum(rig.payload, rig.payload.mass_kg, accel, t, s)  # noqa: E731
    ref = np.zeros(2)
    q4_plant, q4_ref = [], []
    for n in range(int(6.0 / DT)):
        t = n * DT
        dyn.advance_moving(x, np.zeros(3), False, base_vector(0.0, tilt_at(t)), base_vector(0.0, tilt_at(t + DT)),
                           p, DT, 1)
        ref = rk4_step(pendulum, t, ref, DT)
        q4_plant.append(x[dyn.Q + 3])
        q4_ref.append(ref[0])
    q4_plant, q4_ref = np.array(q4_plant), np.array(q4_ref)
    assert np.max(np.abs(q4_ref)) > math.radians(0.5)  # the forcing is felt
    assert np.max(np.abs(q4_plant - q4_ref)) < 0.02 * np.max(np.abs(q4_ref))
    assert np.max(np.abs(x[dyn.Q:dyn.Q + 3] - Q0)) < 1e-4  # the shut valves held the crane on the deck


def rigid_w(point_deck, surge_m: float, heave_m: float, pitch_rad: float, r0) -> np.ndarray:
    """A point fixed on the deck (deck axes, from joint 1) in W's x-z plane, by composing pose.py's rigid
    transforms in 3-D: p_B = [x, 0, z] + R_BP [point + r0] (W: joint 1 at the neutral pose). Independent of the
    plant's planar formula."""
    r = np.array(pm.rotation_matrix(0.0, pitch_rad, 0.0))
    a = np.array([point_deck[0] + r0[0], 0.0, point_deck[1] + r0[1]])
    w = np.array([surge_m, 0.0, heave_m]) + r @ a - np.array([r0[0], 0.0, r0[1]])
    return np.array([w[0], w[2]])


class SeaMotion:
    """Pitch, surge and heave sines of different frequencies: the deck's whole in-plane motion. The pitch is large
    (0.2 rad, beyond the platform's envelope: a test of the equations) so the centripetal term, phi_dot^2 against
    phi_ddot ~ the amplitude in rad, stands out of the tolerances."""

    pitch, wp = 0.2, 2.0 * math.pi * 0.5
    surge, ws = 0.05, 2.0 * math.pi * 0.7
    heave, wh = 0.05, 2.0 * math.pi * 0.6

    def pose(self, t):  # surge, heave, pitch
        return self.surge * math.sin(self.ws * t), self.heave * math.sin(self.wh * t), self.pitch * math.sin(self.wp * t)

    def deck(self, t) -> tuple[DeckMotion, float]:
        """What the plant is given (phi = -pitch), and the heave acceleration."""
        p, wp = self.pitch, self.wp
        deck = deck_motion(0.0, p * math.sin(wp * t), p * wp * math.cos(wp * t), -p * wp * wp * math.sin(wp * t),
                           self.surge * math.sin(self.ws * t), -self.surge * self.ws ** 2 * math.sin(self.ws * t))
        return deck, -self.heave * self.wh ** 2 * math.sin(self.wh * t)


def second_difference(f, t, h=1e-3):
    return (f(t + h) - 2.0 * f(t) + f(t - h)) / (h * h)


def test_truth_tool_global_is_the_composed_rigid_transform_and_its_acceleration_the_kernels(params, rig):
    """tool_global against the same motion built by composing rigid transforms (surge, heave, pitch about the
    platform's centre, r0 != 0), and along a simulated trajectory (valves open, everything moving) its second
    time difference against the kernel's tool acceleration plus joint 1's, the latter differentiated numerically
    from the rigid transforms: a wrong sign or a missing centripetal, lever or surge term fails it."""
    r0 = np.array(rig.geometry.base_offset_m)
    assert np.linalg.norm(r0) > 0.0
    st = initial_state(params, Q0 + (0.05,))
    local = np.array(truth(params, st, 0.0).tool_local)
    for surge, heave, pitch in ((0.0, 0.0, 0.0), (0.07, -0.1, 0.03), (-0.12, 0.2, -0.06)):
        tr = truth(params, st, heave, -pitch, surge)
        np.testing.assert_allclose(tr.tool_global, rigid_w(local, surge, heave, pitch, r0), rtol=0, atol=1e-14)

    sea = SeaMotion()
    joint1 = lambda t: rigid_w((0.0, 0.0), *sea.pose(t), r0)  # noqa: E731
    x = st.x.copy()
    u = np.array([0.2, -0.1, 0.1])
    n = 400
    pos, acc = [], []
    for k in range(n):
        t = k * DT
        deck, zdd = sea.deck(t)
        a = np.empty(2)
        dyn.accelerations_moving(x, u, True, base_vector(zdd, deck), params, a)
        acc.append(a + second_difference(joint1, t))
        surge, heave, _pitch = sea.pose(t)
        pos.append(truth(params, st.__class__(t, x), heave, deck.angle_rad, surge).tool_global)
        deck1, zdd1 = sea.deck(t + DT)
        dyn.advance_moving(x, u, True, base_vector(zdd, deck), base_vector(zdd1, deck1), params, DT, 1)
    pos, acc = np.array(pos), np.array(acc)
    fd = (pos[2:] - 2 * pos[1:-1] + pos[:-2]) / DT**2
    scale = np.max(np.abs(acc[1:-1]))
    assert scale > 0.1
    assert np.max(np.abs(fd - acc[1:-1])) < 0.02 * scale


def test_locked_crane_on_a_pitching_surging_heaving_deck_swings_the_payload_as_a_pendulum_on_the_rigid_motion(params, rig):
    """Valves shut (the crane rides the deck, up to the oil), the deck pitches about the platform's centre with
    joint 1 at r0, surges and heaves: the plant's q4 follows eq. (24) driven by P's absolute acceleration, the
    second time difference of P carried by the composed rigid transforms (no formula of the plant's)."""
    r0 = np.array(rig.geometry.base_offset_m)
    sea = SeaMotion()
    x = initial_state(params, Q0 + (0.0,)).x.copy()
    p_l = np.array(truth(params, initial_state(params, Q0 + (0.0,)), 0.0).tool_local)
    tool = lambda t: rigid_w(p_l, *sea.pose(t), r0)  # noqa: E731
    # PlantParams(rig): the payload's mass unperturbed
    pendulum = lambda t, s: reference_pendulum(rig.payload, rig.payload.mass_kg, lambda u: second_difference(tool, u), t, s)  # noqa: E731

    ref = np.zeros(2)
    q4_plant, q4_ref = [], []
    for n in range(int(4.0 / DT)):
        t = n * DT
        d0, z0 = sea.deck(t)
        d1, z1 = sea.deck(t + DT)
        dyn.advance_moving(x, np.zeros(3), False, base_vector(z0, d0), base_vector(z1, d1), params, DT, 1)
        ref = rk4_step(pendulum, t, ref, DT)
        q4_plant.append(x[dyn.Q + 3])
        q4_ref.append(ref[0])
    q4_plant, q4_ref = np.array(q4_plant), np.array(q4_ref)
    assert np.max(np.abs(q4_ref)) > math.radians(3.0)  # surge and pitch swing it hard
    assert np.max(np.abs(q4_plant - q4_ref)) < 0.02 * np.max(np.abs(q4_ref))
    assert np.max(np.abs(x[dyn.Q:dyn.Q + 3] - Q0)) < 1e-3  # the shut valves held the crane on the deck


def test_imu_feels_the_absolute_motion_on_a_tilted_deck(params):
    """At rest on a statically tilted deck the hanging pendulum's IMU reads g along the rod, as on a level one."""
    tilt = DeckMotion(math.radians(4.0))
    st = initial_state(params, Q0 + (0.0,), tilt=tilt)
    f = np.empty(2)
    dyn.imu_specific_force(st.x, np.zeros(3), False, base_vector(0.0, tilt), params, 0.1, f)
    np.testing.assert_allclose(f, (0.0, dyn.GRAVITY_MPS2), atol=1e-9)
    rolled = DeckMotion(0.0, 0.0, 0.0, 0.1)
    f_roll = np.empty(2)
    dyn.imu_specific_force(initial_state(params, Q0 + (0.0,), tilt=rolled).x, np.zeros(3), False,
                           base_vector(0.0, rolled), params, 0.1, f_roll)
    assert f_roll[1] == pytest.approx(dyn.GRAVITY_MPS2 * math.cos(0.1), rel=1e-6)  # roll: in-plane g cos(roll)


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_paper_c_with_2_deg_pitch_at_0p1_hz_holds_the_tool_point_in_w(seed):
    """The shipped paper-c-pitch (noise on, the 10 % plant/model mismatch kept): the controller maps the held
    point into the deck frame through heave and pitch each period, so the motion-compensation efficiency is
    >= 99 % (0.999 on seeds 1-4; 0.72 when it compensated heave only, docs/results.md)."""
    m = simulate(load_scenario("paper-c-pitch", [f"seed={seed}"]), None).metrics
    assert m["C_motion_deviation_horizontal_rms_m"] > 0.02  # the pitch alone would move the tool ~28 mm RMS
    assert m["C_motion_efficiency"] >= 0.99
    assert m["C_motion_efficiency_horizontal"] >= 0.99 and m["C_motion_efficiency_vertical"] >= 0.99
    assert m["C_q4_peak_deg"] < 0.5


def test_the_controllers_leg_feedback_gives_back_the_pose_the_legs_were_made_from():
    """hil.sim.leg_feedback against the inverse kinematics (round trip) and against platform_motion's own forward
    kinematics, from a guess off by centimetres and degrees; bad feedback is a clear error."""
    from hil.sim.leg_feedback import pose_from_leg_lengths

    g = pm.EM1500_GEOMETRY
    for pose in (pm.Pose(0.05, -0.02, 0.1, 0.01, -0.03, 0.02), pm.Pose(-0.1, 0.0, -0.2, 0.0, 0.06, 0.0)):
        legs = pm.leg_lengths(g, pose)
        guess = pm.Pose(pose.x_m + 0.02, pose.y_m - 0.01, pose.z_m + 0.03, pose.roll_rad + 0.01,
                        pose.pitch_rad - 0.02, pose.yaw_rad)
        got = pose_from_leg_lengths(g, legs, guess)
        np.testing.assert_allclose(got.as_tuple(), pose.as_tuple(), rtol=0, atol=1e-10)
        noisy = [v + 5e-5 * (-1) ** i for i, v in enumerate(legs)]
        np.testing.assert_allclose(pose_from_leg_lengths(g, noisy, pose).as_tuple(),
                                   pm.forward_kinematics(g, noisy, guess=pose).as_tuple(), rtol=0, atol=1e-9)
    with pytest.raises(pm.ForwardKinematicsError, match="no pose"):
        pose_from_leg_lengths(g, [float("nan")] + list(legs[1:]), pm.Pose())


def test_warming_the_leg_feedback_reaches_its_solver_and_measures_the_tilt_it_was_given():
    """The controller warms the leg feedback before readiness: a level pose never reaches the numba solver, so the
    warm-up's tilted pose must (its dispatcher then holds a compiled signature), and it reads that tilt back."""
    from hil.sim import leg_feedback
    from hil.sim.loop import WARM_TILT, measured_deck, warm_leg_feedback

    setup = build(load_scenario("paper-c-pitch", ["duration_s=0.05"]))
    warm_leg_feedback(setup)
    assert leg_feedback._newton.signatures  # compiled (or loaded from the cache) by the warm-up
    surge, _heave, pitch = measured_deck(setup.platform_geometry, pm.leg_lengths(setup.platform_geometry, WARM_TILT),
                                         WARM_TILT)
    assert surge == pytest.approx(WARM_TILT.x_m, abs=1e-9) and pitch == pytest.approx(WARM_TILT.pitch_rad, abs=1e-9)
