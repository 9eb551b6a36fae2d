"""The model-based q4 observer against noise-free IMU data from a simulated free pendulum (eq. 24)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from crane_controller import ControllerParams
from crane_controller.estimator import (
    ESTIMATE_UNSTARTED,
    PendulumEstimate,
    estimate_step,
)
from crane_controller.model import GRAVITY_MPS2
from hil.plant.params import load_rig
from hil.scenario.build import nominal_model

MODEL = nominal_model(load_rig())
PAYLOAD = MODEL.payload
R = MODEL.imu_distance_m
GAINS = ControllerParams(model=MODEL).estimator
DT = 1.0 / ControllerParams(model=MODEL).rate_hz
G = GRAVITY_MPS2


def qdd4(q, w):
    """Eq. (24) with the pivot at rest."""
    jp = PAYLOAD.inertia_pivot_kgm2
    return -(PAYLOAD.damping_Nms * w + PAYLOAD.mass_kg * G * PAYLOAD.com_distance_m * math.sin(q)) / jp


_CACHE: dict = {}


def free_swing(q0_deg: float, duration_s: float):
    """Noise-free IMU samples at the controller rate: t, q4, gyro, f_t, f_r."""
    key = (q0_deg, duration_s)
    if key not in _CACHE:
        t = np.arange(0.0, duration_s + DT / 2, DT)
        sol = solve_ivp(lambda _, y: [y[1], qdd4(y[0], y[1])], (0.0, duration_s), [math.radians(q0_deg), 0.0],
                        t_eval=t, method="DOP853", rtol=1e-11, atol=1e-12)
        q, w = sol.y
        acc = np.array([qdd4(a, b) for a, b in zip(q, w)])
        f_t = R * acc + G * np.sin(q)
        f_r = R * w**2 + G * np.cos(q)
        _CACHE[key] = (t, q, w, f_t, f_r)
    return _CACHE[key]


def run_observer(q0_deg, duration_s, gyro_bias=0.0):
    t, q, w, f_t, f_r = free_swing(q0_deg, duration_s)
    est = ESTIMATE_UNSTARTED
    out = []
    for i in range(len(t)):
        est = estimate_step(PAYLOAD, R, GAINS, est, w[i] + gyro_bias, f_t[i], f_r[i], (0.0, 0.0), 0.0, DT)
        out.append(est)
    return t, q, out


def test_first_call_starts_from_the_static_reading():
    q0 = math.radians(30.0)
    k = 1.0 - PAYLOAD.mass_kg * PAYLOAD.com_distance_m * R / PAYLOAD.inertia_pivot_kgm2
    f_t, f_r = 1.7, 9.3
    est = estimate_step(PAYLOAD, R, GAINS, ESTIMATE_UNSTARTED, 0.25, f_t, f_r, (0.0, 0.0), 0.0, DT)
    # the gyro's averages (the stillness judgement) start from its first reading
    assert est == PendulumEstimate(pytest.approx(math.atan2(f_t / k, f_r)), 0.25, 0.0, True, 0.0, 0.0, 0.25, 0.25, 0.0,
                                   False)  # not aligned: nothing learnt yet
    # released from rest at q0: f_t = r qdd4 + g sin q0 = k g sin q0, f_r = g cos q0 -> exactly q0
    f_t0 = R * qdd4(q0, 0.0) + G * math.sin(q0)
    est = estimate_step(PAYLOAD, R, GAINS, ESTIMATE_UNSTARTED, 0.0, f_t0, G * math.cos(q0), (0.0, 0.0), 0.0, DT)
    assert est.q4_rad == pytest.approx(q0, abs=1e-12)
    assert est.started


def test_at_rest_hanging_it_stays_at_zero():
    est = ESTIMATE_UNSTARTED
    for _ in range(200):
        est = estimate_step(PAYLOAD, R, GAINS, est, 0.0, 0.0, G, (0.0, 0.0), 0.0, DT)
    assert est.q4_rad == 0.0 and est.gyro_bias_radps == 0.0


SMALL_SWING_DEG = [2.0, 4.0]
# The paper's test drops the payload at 45 deg; 10 deg is a moderate swing.
LARGE_SWING_DEG = [10.0, 45.0]


@pytest.mark.parametrize("q0_deg", SMALL_SWING_DEG)
def test_observer_tracks_a_small_free_swing_to_five_hundredths_of_a_degree(q0_deg):
    t, q, out = run_observer(q0_deg, 6.0)
    err = np.degrees(np.abs(np.array([e.q4_rad for e in out]) - q))
    assert err[0] < 1e-9
    assert err[t >= 2.0].max() < 0.05
    rate_err = np.abs(np.array([e.rate_radps for e in out]) - free_swing(q0_deg, 6.0)[2])
    assert rate_err.max() < 1e-3


@pytest.mark.parametrize("q0_deg", LARGE_SWING_DEG)
def test_observer_tracks_a_large_free_swing_to_five_hundredths_of_a_degree(q0_deg):
    t, q, out = run_observer(q0_deg, 6.0)
    err = np.degrees(np.abs(np.array([e.q4_rad for e in out]) - q))
    assert err[t >= 2.0].max() < 0.05


@pytest.mark.parametrize("bias", [0.01, -0.005, 0.003])
def test_observer_converges_to_a_constant_gyro_bias_within_20_s(bias):
    t, q, out = run_observer(5.0, 25.0, gyro_bias=bias)
    b = np.array([e.gyro_bias_radps for e in out])
    err = np.degrees(np.abs(np.array([e.q4_rad for e in out]) - q))
    assert out[0].gyro_bias_radps == 0.0
    after = t >= 20.0
    assert np.all(np.abs(b[after] - bias) < 0.1 * abs(bias))
    # while the bias is learnt the angle is pulled back too: no drift of bias*t
    assert err[after].max() < 0.1 + 0.05  # deg; free drift would be |bias| * 20 s ~ up to 11 deg
    assert np.abs(b[after] - bias).max() < np.abs(b[(t > 5.0) & (t < 6.0)] - bias).min()


def test_observer_with_bias_and_no_correction_drifts():
    """Control experiment: with zero gains the bias integrates into the angle (so the test above means something)."""
    from crane_controller.estimator import EstimatorGains

    t, q, w, f_t, f_r = free_swing(5.0, 25.0)
    est = ESTIMATE_UNSTARTED
    for i in range(len(t)):
        est = estimate_step(PAYLOAD, R, EstimatorGains(0.0, 0.0), est, w[i] + 0.01, f_t[i], f_r[i], (0.0, 0.0), 0.0, DT)
    assert abs(est.q4_rad - q[-1]) > 0.2  # ~0.01 rad/s * 25 s


@pytest.mark.parametrize("accel_bias", [0.02, -0.015])
def test_accelerometer_bias_is_learnt_while_the_pendulum_hangs_still(accel_bias):
    """A still pendulum hangs along gravity: the tangential reading it still shows is bias."""
    gains = ControllerParams(model=MODEL).estimator
    k = 1.0 - PAYLOAD.mass_kg * PAYLOAD.com_distance_m * R / PAYLOAD.inertia_pivot_kgm2
    est = ESTIMATE_UNSTARTED
    rng = np.random.default_rng(3)
    for _ in range(int(30.0 / DT)):
        est = estimate_step(PAYLOAD, R, gains, est, 0.002 * rng.standard_normal(),
                            accel_bias + 0.02 * rng.standard_normal(), GRAVITY_MPS2, (0.0, 0.0), 0.0, DT)
    assert est.accel_bias_mps2 == pytest.approx(accel_bias, abs=0.003)
    assert abs(math.degrees(est.q4_rad)) < 0.03  # without the bias it would read accel_bias / (k g)
    assert abs(math.degrees(accel_bias / (k * GRAVITY_MPS2))) > 0.08


def test_no_bias_is_learnt_from_a_swinging_pendulum():
    t, q, w, f_t, f_r = free_swing(2.0, 20.0)
    gains = ControllerParams(model=MODEL).estimator
    est = ESTIMATE_UNSTARTED
    for i in range(len(t)):
        est = estimate_step(PAYLOAD, R, gains, est, w[i], f_t[i], f_r[i], (0.0, 0.0), 0.0, DT)
    assert est.accel_bias_mps2 == 0.0 and est.still_s == 0.0


def hanging_still(accel_bias: float, gyro_bias: float, seconds: float, seed: int = 5):
    """The observer on a pendulum hanging still, with the reference rig's noise and the given biases."""
    gains = ControllerParams(model=MODEL).estimator
    est = ESTIMATE_UNSTARTED
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(int(seconds / DT)):
        est = estimate_step(PAYLOAD, R, gains, est, gyro_bias + 0.002 * rng.standard_normal(),
                            accel_bias + 0.02 * rng.standard_normal(), GRAVITY_MPS2, (0.0, 0.0), 0.0, DT)
        out.append(est)
    return out


@pytest.mark.parametrize("gyro_bias", [0.009, -0.006, 0.004])
def test_a_still_pendulum_gives_away_both_biases_within_two_seconds(gyro_bias):
    """Still is judged from the gyro's own variation, so a gyro bias above the stillness threshold (3 sigma
    of the rig's 0.003 rad/s) does not hide it; the gyro then reads its bias and the angle is the hanging one.
    (Scenario B gives the observer 2 s before its move: with only the slow innovation loop the gyro
    bias was still ~90 % unknown then, and the angle it had picked up made the tool leave the line.)"""
    out = hanging_still(0.015, gyro_bias, 2.0)
    end = out[-1]
    assert end.still_s > 1.0
    assert end.gyro_bias_radps == pytest.approx(gyro_bias, abs=0.0005)
    assert end.accel_bias_mps2 == pytest.approx(0.015, abs=0.004)
    assert abs(math.degrees(end.q4_rad)) < 0.05  # the bias alone would read 0.11 deg, 0.009 rad/s unlearnt ~0.5 deg


def test_stillness_is_not_the_gyro_bias_estimate():
    """The judgement uses the raw gyro: a constant reading is still whatever its value."""
    gains = ControllerParams(model=MODEL).estimator
    est = ESTIMATE_UNSTARTED
    for _ in range(200):
        est = estimate_step(PAYLOAD, R, gains, est, 0.02, 0.0, G, (0.0, 0.0), 0.0, DT)
    assert est.still_s > 0.9 and est.gyro_bias_radps > 0.01  # learning it: 0.02 rad/s is no swing


@pytest.mark.parametrize("q0_deg", [0.2, 2.0])
def test_a_swinging_pendulum_teaches_no_gyro_bias(q0_deg):
    t, q, w, f_t, f_r = free_swing(q0_deg, 20.0)
    gains = ControllerParams(model=MODEL).estimator
    est = ESTIMATE_UNSTARTED
    for i in range(len(t)):
        est = estimate_step(PAYLOAD, R, gains, est, w[i], f_t[i], f_r[i], (0.0, 0.0), 0.0, DT)
        assert est.still_s < gains.still_for_s
    assert est.gyro_bias_radps == pytest.approx(0.0, abs=1e-4)


def test_the_biases_start_as_the_running_mean_of_the_still_time():
    """Right after the still judgement, each bias is the mean of what it has seen, not a first-order filter
    from zero: with 0.5 s of learning a filter at 2 /s would still miss exp(-1) = 37 % of either bias. The
    still window that proved the stillness counts: at the sample that proves it, the biases are its mean."""
    gyro_bias, accel_bias = 0.006, 0.015
    gains = ControllerParams(model=MODEL).estimator
    out = hanging_still(accel_bias, gyro_bias, 1.0)  # still from the start, proven at 0.5 s, learning to 1 s
    proven = next(e for e in out if e.learnt_s > 0.0)
    assert proven.learnt_s == pytest.approx(gains.still_for_s, abs=DT)
    # the mean of ~100 samples: within 4 sigma of the noise's mean (0.002 / 10 and 0.02 / 10)
    assert proven.gyro_bias_radps == pytest.approx(gyro_bias, abs=0.0008)
    assert proven.accel_bias_mps2 == pytest.approx(accel_bias, abs=0.008)
    end = out[-1]
    assert 0.95 < end.learnt_s <= 1.0 + DT
    assert end.gyro_bias_radps == pytest.approx(gyro_bias, abs=0.0006)
    assert end.accel_bias_mps2 == pytest.approx(accel_bias, abs=0.006)


def jittered_still(last_gyro_radps: float, last_force_mps2: float, gyro_bias: float, accel_bias: float):
    """A pendulum hanging still on a tool that jitters (an MRU's noise in the command): the IMU reads
    alternating +-3 mrad/s and +-0.3 m/s^2 the observer is not told of, then, the sample the phase proves
    still, a swing's instantaneous reading; after it the phase breaks (the tool accelerates)."""
    gains = ControllerParams(model=MODEL).estimator
    est = ESTIMATE_UNSTARTED
    i = 0
    while est.still_s + DT < gains.still_for_s:  # up to the sample before the proof
        i += 1
        sign = 1.0 if i % 2 else -1.0
        est = estimate_step(PAYLOAD, R, gains, est, gyro_bias + 0.003 * sign, accel_bias + 0.3 * sign, G,
                            (0.0, 0.0), 0.0, DT)
    est = estimate_step(PAYLOAD, R, gains, est, gyro_bias + last_gyro_radps, accel_bias + last_force_mps2, G,
                        (0.0, 0.0), 0.0, DT)
    assert est.learnt_s > 0.0  # the phase was proven still
    est = estimate_step(PAYLOAD, R, gains, est, gyro_bias, accel_bias, G, (0.05, 0.0), 0.0, DT)
    assert est.still_s == 0.0  # and broke a sample later
    return est


@pytest.mark.parametrize("last_gyro_radps, last_force_mps2", [(0.012, -0.16), (-0.009, 0.3), (0.0, 0.0)])
def test_a_short_still_phase_learns_its_window_not_its_last_sample(last_gyro_radps, last_force_mps2):
    """vessel-head-mru-mid-grade seed 2 before this: a still phase proven at t = 24.34 s broke a sample
    later; its last sample (gyro -12 mrad/s, f_t -0.16 m/s^2 of a swing and the tool's jitter) became both
    biases, and the estimate leant 2.6 deg while the payload hung within 0.2 deg. Its window's means were
    0.23 mrad/s and 0.013 m/s^2: learnt from the window, the phantom never starts."""
    gyro_bias, accel_bias = 0.002, 0.01
    est = jittered_still(last_gyro_radps, last_force_mps2, gyro_bias, accel_bias)
    n = ControllerParams(model=MODEL).estimator.still_for_s / DT
    # the window's mean: the jitter cancels pairwise, the last sample weighs 1 / n
    assert est.gyro_bias_radps == pytest.approx(gyro_bias, abs=0.003 + abs(last_gyro_radps) / n * 1.5)
    assert est.accel_bias_mps2 == pytest.approx(accel_bias, abs=0.3 / n + abs(last_force_mps2) / n * 1.5)
    # then 5 s hanging still on the jittering tool, never still again (it keeps accelerating a little): the
    # angle stays near zero; from the last sample's biases it would lean 0.16-0.3 / (k g) = 1.2-2.2 deg
    gains = ControllerParams(model=MODEL).estimator
    for i in range(int(5.0 / DT)):
        sign = 1.0 if i % 2 else -1.0
        est = estimate_step(PAYLOAD, R, gains, est, gyro_bias + 0.003 * sign, accel_bias + 0.3 * sign, G,
                            (0.02, 0.0), 0.0, DT)
        assert est.still_s == 0.0
    assert abs(math.degrees(est.q4_rad - math.atan2(-0.02, G))) < 0.15


def test_aligned_only_once_the_biases_are_learnt():
    gains = ControllerParams(model=MODEL).estimator
    out = hanging_still(0.015, 0.004, 1.5)
    aligned_at = next(i for i, e in enumerate(out) if e.aligned) * DT
    # still after still_for_s, then align_s of learning
    assert aligned_at == pytest.approx(gains.still_for_s + gains.align_s, abs=3 * DT)
    assert all(e.aligned for e in out[int(aligned_at / DT):])  # it stays aligned


@pytest.mark.parametrize("q0_deg", [2.0, 45.0])
def test_a_real_swing_aligns_at_once(q0_deg):
    """A swing the gyro shows is damped before any bias is learnt (paper-a drops the payload at 45 deg)."""
    _t, _q, out = run_observer(q0_deg, 1.0)
    first = next(i for i, e in enumerate(out) if e.aligned)
    assert first * DT < 0.1 and out[-1].learnt_s == 0.0


def test_alignment_can_be_switched_off():
    gains = ControllerParams(model=MODEL).estimator._replace(align_s=0.0)
    est = estimate_step(PAYLOAD, R, gains, ESTIMATE_UNSTARTED, 0.0, 0.0, G, (0.0, 0.0), 0.0, DT)
    assert est.aligned
