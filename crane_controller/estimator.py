"""q4 from the pendulum IMU's raw gyro and specific force (a model-based observer).

An accelerometer on a swinging pendulum does not read its angle: at the centre of oscillation
it reads none. The IMU sits at distance r from P along the rod, where the tangential specific
force is
    f_t = a_P . t + r qdd4 + g' sin q4,   t = [cos q4, sin q4],  g' = g + heave accel,
and qdd4 follows eq. (24). Substituting (24), f_t = k (g' sin q4 + a_P . t) - r b qd4 / J_P with
k = 1 - m Lc r / J_P, so near the pivot (small r) the angle is observable.

The observer integrates the gyro (minus an estimated bias) and corrects angle and bias from the
innovation of f_t, with the tool acceleration a_P taken from the controller's own command:
    q4 += kq dt nu / H,  bias -= kb dt nu / H,   nu = f_t - f_t(predicted),  H = k g' cos q4,
whose error dynamics are s^2 + kq s + kb (stable for kq, kb > 0). It starts from the static
reading q4 = atan2(f_t / k, f_r).

A constant accelerometer bias looks exactly like an angle (0.02 m/s^2 reads as 0.15 deg), so it
is learnt where the angle is known: a pendulum that is still while the tool does not accelerate
horizontally hangs along gravity, q4 = -atan(a_P1 / g') ~ 0 (a zero-velocity update). Then the
residual f_t - k a_P1 is the bias (followed with rate ka), the gyro reads its own bias (rate kg),
and the angle is pulled to the hanging one (rate ka): what the angle picked up from the gyro bias
before it was known goes too. Until 1/ka (1/kg) of still time has been learnt, both biases take the
running mean of what was learnt so far (gain dt / learnt time): a first-order filter at rate k
alone keeps exp(-k t) of its zero start, 5 % after the 1.5 s a scenario may give before a move.
The window that proves a phase still (`still_for_s`) is the first measurement, its means weighted by its
length: a phase may break a sample after its proof, and one sample of a pendulum on a jittering tool
(an MRU's noise fed forward) reads its swing, not its biases.

"Still" is judged from the raw gyro alone, its 0.2 s average against its 1 s average (a swing
shows as their difference; a gyro bias, not yet learnt, as neither), so the judgement does not
wait for the bias it is there to find.

Alignment (as an inertial unit aligns before it navigates): until the biases have been learnt over
`align_s` of still time beyond the proving window, or the gyro shows a swing larger than a phantom
could be (its 0.2 s and 1 s averages `swing_seen_radps` apart: about 0.2 deg at the rig's 1.4 s
period), the estimate is
not `aligned` and the controller does not damp on it. A phantom lean from unlearnt biases (0.014
m/s^2 reads as 0.12 deg) would otherwise move the tool and swing the very payload whose stillness
the learning needs.
"""
from __future__ import annotations

from math import atan2, cos, exp, sin
from typing import NamedTuple

from .model import GRAVITY_MPS2, PayloadModel


class EstimatorGains(NamedTuple):
    angle_per_s: float  # kq
    bias_per_s2: float  # kb
    accel_bias_per_s: float = 2.0  # ka: accelerometer-bias (and hanging-angle) learning rate while still (1/s)
    still_rate_radps: float = 0.002  # "still": the gyro's 0.2 s average within this of its 1 s average ...
    still_accel_mps2: float = 0.01  # ... and |a_P1| below this ...
    still_for_s: float = 0.5  # ... without a break for this long (a swing of > 0.04 deg never is)
    gyro_bias_still_per_s: float = 2.0  # kg: gyro-bias learning rate while still (the gyro reads only its bias)
    align_s: float = 0.5  # still time learnt before the estimate drives the damping (0: aligned at once)
    swing_seen_radps: float = 0.01  # ... unless the gyro's averages are this far apart (a real swing)


class PendulumEstimate(NamedTuple):
    q4_rad: float
    rate_radps: float
    gyro_bias_radps: float
    started: bool
    accel_bias_mps2: float = 0.0  # tangential accelerometer bias learnt while still
    still_s: float = 0.0  # how long the pendulum has been still
    rate_average_radps: float = 0.0  # the raw gyro through a 0.2 s first-order average
    gyro_slow_radps: float = 0.0  # the raw gyro through a 1 s first-order average
    learnt_s: float = 0.0  # still time the biases have been learnt over (all still phases)
    aligned: bool = False  # biases learnt for align_s, or a swing seen: fit to damp on
    still_gyro_radps: float = 0.0  # the raw gyro's mean over the current still phase
    still_force_mps2: float = 0.0  # f_t - k a_P1's mean over the current still phase


ESTIMATE_UNSTARTED = PendulumEstimate(0.0, 0.0, 0.0, False)


def _pivot_factor(payload: PayloadModel, imu_distance_m: float) -> float:
    return 1.0 - payload.mass_kg * payload.com_distance_m * imu_distance_m / payload.inertia_pivot_kgm2


def estimate_step(
    payload: PayloadModel,
    imu_distance_m: float,
    gains: EstimatorGains,
    est: PendulumEstimate,
    gyro_radps: float,
    f_tangential_mps2: float,
    f_radial_mps2: float,
    tool_accel_mps2: tuple[float, float],
    heave_accel_mps2: float,
    dt_s: float,
) -> PendulumEstimate:
    g_eff = GRAVITY_MPS2 + heave_accel_mps2
    k = _pivot_factor(payload, imu_distance_m)
    if not est.started:
        q4 = atan2(f_tangential_mps2 / k, f_radial_mps2)
        # Every field given (numba types a NamedTuple by the fields passed); rate: bias not yet known.
        return PendulumEstimate(q4, gyro_radps, 0.0, True, 0.0, 0.0, gyro_radps, gyro_radps, 0.0,
                                gains.align_s <= 0.0, 0.0, 0.0)
    rate = gyro_radps - est.gyro_bias_radps
    # Trapezoid: the newest sample alone would leave the angle half a sample behind the swing.
    q4 = est.q4_rad + 0.5 * (rate + est.rate_radps) * dt_s
    s, c = sin(q4), cos(q4)
    a1, a2 = tool_accel_mps2
    jp = payload.inertia_pivot_kgm2
    mlc = payload.mass_kg * payload.com_distance_m
    qdd4 = -(payload.damping_Nms * rate + mlc * (g_eff * s + a1 * c + a2 * s)) / jp
    predicted = a1 * c + a2 * s + imu_distance_m * qdd4 + g_eff * s
    accel_bias = est.accel_bias_mps2
    gyro_bias = est.gyro_bias_radps
    rate_avg = est.rate_average_radps + dt_s / (0.2 + dt_s) * (gyro_radps - est.rate_average_radps)
    gyro_slow = est.gyro_slow_radps + dt_s / (1.0 + dt_s) * (gyro_radps - est.gyro_slow_radps)
    swinging = abs(rate_avg - gyro_slow)
    quiet = swinging < gains.still_rate_radps and abs(a1) < gains.still_accel_mps2
    still = est.still_s + dt_s if quiet else 0.0
    # The phase's means, kept from its first quiet sample: what it measures once it has proven still.
    gyro_mean = est.still_gyro_radps + dt_s / still * (gyro_radps - est.still_gyro_radps) if quiet else 0.0
    force_mean = est.still_force_mps2 + dt_s / still * (f_tangential_mps2 - k * a1 - est.still_force_mps2) \
        if quiet else 0.0
    learnt = est.learnt_s
    # learnt counts the proving windows: align_s of learning beyond the first one.
    aligned = est.aligned or swinging > gains.swing_seen_radps or learnt >= gains.still_for_s + gains.align_s
    if still >= gains.still_for_s and est.still_s < gains.still_for_s:
        # The phase has just proven still: its whole window is the measurement, weighted by its length. Its
        # last sample alone would not do: a phase may end a sample later, and one sample of a pendulum on a
        # jittering tool (an MRU's noise fed forward) reads its swing, not its bias (docs/prediction.md).
        learnt += still
        window = still / learnt  # the running mean's weight of the window, until the filters' own is larger
        accel_bias += max(1.0 - exp(-gains.accel_bias_per_s * still), window) * (force_mean - accel_bias)
        gyro_bias += max(1.0 - exp(-gains.gyro_bias_still_per_s * still), window) * (gyro_mean - gyro_bias)
        q4 += gains.accel_bias_per_s * dt_s * (-atan2(a1, g_eff) - q4)
    elif still >= gains.still_for_s:
        learnt += dt_s
        mean_gain = dt_s / learnt  # the running mean's gain, until the filter's own rate is larger
        accel_bias += max(gains.accel_bias_per_s * dt_s, mean_gain) * (f_tangential_mps2 - k * a1 - accel_bias)
        gyro_bias += max(gains.gyro_bias_still_per_s * dt_s, mean_gain) * (gyro_radps - gyro_bias)
        q4 += gains.accel_bias_per_s * dt_s * (-atan2(a1, g_eff) - q4)
    h = k * g_eff * c
    if abs(h) < 1e-3:  # near horizontal the tangential force says nothing of the angle
        return PendulumEstimate(q4, rate, gyro_bias, True, accel_bias, still, rate_avg, gyro_slow, learnt, aligned,
                                gyro_mean, force_mean)
    correction = (f_tangential_mps2 - accel_bias - predicted) / h
    return PendulumEstimate(
        q4 + gains.angle_per_s * dt_s * correction,
        rate,
        gyro_bias - gains.bias_per_s2 * dt_s * correction,
        True,
        accel_bias,
        still,
        rate_avg,
        gyro_slow,
        learnt,
        aligned,
        gyro_mean,
        force_mean,
    )
