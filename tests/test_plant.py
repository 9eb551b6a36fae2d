"""The simulated rig (hil/plant): pendulum physics, load holding, leakage creep, valves, spool, sensors."""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np
import pytest

from hil.plant import dynamics as dyn
from hil.plant.model import PlantInputs, PlantParams, initial_state, pack, step, truth
from hil.plant.params import Rig, load_rig
from hil.plant.sensors import SensorNoise, sense

Q0 = (math.radians(60.0), math.radians(60.0), 0.2)  # a mid-workspace pose
DT = 5.0e-4  # 2 kHz plant step


class Plant(NamedTuple):
    rig: Rig
    params: np.ndarray


@pytest.fixture(scope="module")
def plant() -> Plant:
    rig = load_rig()
    params = pack(PlantParams(rig))
    # warm the numba kernels once (cache=True: compiled once per machine, loaded once per process)
    st = initial_state(params, Q0 + (0.0,))
    dyn.advance(st.x.copy(), np.zeros(3), False, 0.0, 0.0, params, DT, 1)
    return Plant(rig, params)


def with_payload_damping(rig: Rig, b: float) -> np.ndarray:
    return pack(PlantParams(dataclasses.replace(rig, payload=dataclasses.replace(rig.payload, damping_Nms=b))))


def simulate(params, q4_0, duration_s, u=(0.0, 0.0, 0.0), load_holding_open=False, q=Q0, record_every=1):
    """Every `record_every` plant steps of x, from the static initial_state at q (+ q4_0)."""
    x = initial_state(params, q + (q4_0,)).x.copy()
    n = int(round(duration_s / DT / record_every))
    out = np.empty((n + 1, dyn.N_STATE))
    out[0] = x
    uu = np.asarray(u, dtype=np.float64)
    for i in range(n):
        dyn.advance(x, uu, load_holding_open, 0.0, 0.0, params, DT, record_every)
        out[i + 1] = x
    return out


def pendulum_constants(rig: Rig):
    pl = rig.payload
    jp = pl.inertia_com_kgm2 + pl.mass_kg * pl.com_distance_m**2
    return jp, pl.mass_kg * dyn.GRAVITY_MPS2 * pl.com_distance_m


def swing_energy(rig: Rig, xs: np.ndarray) -> np.ndarray:
    jp, mgl = pendulum_constants(rig)
    return 0.5 * jp * xs[:, dyn.QD + 3] ** 2 + mgl * (1.0 - np.cos(xs[:, dyn.Q + 3]))


# --- pendulum (eq. 24 inside the coupled model) ---


def test_small_angle_period_matches_compound_pendulum(plant):
    xs = simulate(plant.params, math.radians(2.0), 10.0)
    q4 = xs[:, dyn.Q + 3]
    t = np.arange(len(q4)) * DT
    up = np.where((q4[:-1] < 0.0) & (q4[1:] >= 0.0))[0]
    crossings = t[up] - q4[up] * DT / (q4[up + 1] - q4[up])
    assert len(crossings) >= 6
    period = np.diff(crossings).mean()
    jp, mgl = pendulum_constants(plant.rig)
    expected = 2.0 * math.pi * math.sqrt(jp / mgl)
    assert expected == pytest.approx(1.4256, abs=1e-3)
    assert period == pytest.approx(expected, rel=5e-3)


def test_swing_energy_decays_with_damping_at_the_rate_b_over_jp(plant):
    xs = simulate(plant.params, math.radians(10.0), 10.0, record_every=10)
    e = swing_energy(plant.rig, xs)
    peaks = e[1:-1][(e[1:-1] >= e[:-2]) & (e[1:-1] >= e[2:])]
    assert np.all(np.diff(e) <= 1e-12 * e[0])  # never gains energy (held crane, b > 0)
    jp, _ = pendulum_constants(plant.rig)
    expected_ratio = math.exp(-plant.rig.payload.damping_Nms / jp * 10.0)  # E ~ exp(-2 zeta wn t) = exp(-b t / J_P)
    assert e[-1] / e[0] == pytest.approx(expected_ratio, rel=0.02)
    assert len(peaks) == 0 or peaks.max() <= e[0]


def test_swing_energy_is_kept_without_damping(plant):
    params = with_payload_damping(plant.rig, 0.0)
    xs = simulate(params, math.radians(10.0), 10.0, record_every=10)
    e = swing_energy(plant.rig, xs)
    assert np.abs(e / e[0] - 1.0).max() < 1e-3
    # and the damped swing loses orders of magnitude more in the same time
    damped = swing_energy(plant.rig, simulate(plant.params, math.radians(10.0), 10.0, record_every=100))
    assert (1.0 - damped[-1] / damped[0]) > 100.0 * abs(1.0 - e[-1] / e[0])


# --- static start, load holding, leakage creep ---


@pytest.mark.parametrize("q4_deg", [0.0, 30.0])
@pytest.mark.parametrize("q", [Q0, (math.radians(30.0), math.radians(100.0), 0.45), (math.radians(100.0), 0.3, 0.0)])
def test_initial_state_is_static(plant, q, q4_deg):
    st = initial_state(plant.params, q + (math.radians(q4_deg),))
    acc = np.empty(2)
    qdd = dyn.accelerations(st.x, np.zeros(3), True, 0.0, plant.params, acc)
    np.testing.assert_allclose(qdd[:3], 0.0, atol=1e-9)
    np.testing.assert_allclose(st.x[dyn.QD:dyn.QD + 4], 0.0)
    np.testing.assert_allclose(acc, 0.0, atol=1e-9)  # the tool point does not accelerate either
    assert np.all(st.x[dyn.PRESSURE:dyn.PRESSURE + 3] > 0.0)
    assert np.all(st.x[dyn.PRESSURE:dyn.PRESSURE + 3] < plant.rig.hydraulics.supply_pressure_Pa)
    if q4_deg:
        jp, mgl = pendulum_constants(plant.rig)
        assert qdd[3] == pytest.approx(-mgl * math.sin(math.radians(q4_deg)) / jp, rel=1e-9)


def test_closed_load_holding_valve_holds_the_loaded_cylinders(plant):
    xs = simulate(plant.params, 0.0, 10.0, load_holding_open=False, record_every=100)
    drift = np.abs(xs[:, :3] - xs[0, :3]).max(axis=0)
    assert np.all(drift < 1e-6)


def test_open_load_holding_valve_with_spool_at_null_creeps_by_leakage(plant):
    xs = simulate(plant.params, 0.0, 10.0, load_holding_open=True, record_every=100)
    drift = np.abs(xs[-1, :3] - xs[0, :3])
    assert drift.max() > 1e-3  # rad or m: thousands of times the closed-valve bound
    # the folded outer boom sags under its load (q2 folds further)
    assert xs[-1, dyn.Q + 1] > xs[0, dyn.Q + 1]


def test_without_leakage_the_open_valve_at_null_holds_too(plant):
    rig = plant.rig
    params = pack(PlantParams(dataclasses.replace(rig, valves=dataclasses.replace(rig.valves, null_leakage_m3psPa=0.0))))
    xs = simulate(params, 0.0, 10.0, load_holding_open=True, record_every=100)
    assert np.abs(xs[:, :3] - xs[0, :3]).max() < 1e-6


# --- valves and spool ---


@pytest.mark.parametrize("joint", [0, 1, 2])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_opened_valve_moves_its_joint_in_the_expected_direction(plant, joint, sign):
    u = [0.0, 0.0, 0.0]
    u[joint] = 0.3 * sign
    xs = simulate(plant.params, 0.0, 0.3, u=tuple(u), load_holding_open=True, record_every=20)
    moved = xs[-1, :3] - xs[0, :3]
    assert sign * moved[joint] > 1e-2  # u_i > 0 extends cylinder i and raises q_i
    others = [k for k in range(3) if k != joint]
    assert np.all(np.abs(moved[others]) < 0.05 * abs(moved[joint]))


def test_closed_load_holding_valve_blocks_an_opened_spool(plant):
    xs = simulate(plant.params, 0.0, 0.3, u=(0.5, 0.5, 0.5), load_holding_open=False, record_every=20)
    assert np.abs(xs[-1, :3] - xs[0, :3]).max() < 1e-5


def test_spool_follows_a_step_with_the_second_order_response(plant):
    step_u = 0.5
    xs = simulate(plant.params, 0.0, 0.4, u=(step_u, -step_u, step_u), load_holding_open=False)
    t = np.arange(len(xs)) * DT
    zeta = plant.rig.valves.spool_damping
    wn = 2.0 * math.pi * plant.rig.valves.spool_natural_freq_hz
    assert (zeta, plant.rig.valves.spool_natural_freq_hz) == (0.7, 15.0)
    expected_overshoot = math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta**2))
    assert expected_overshoot == pytest.approx(0.046, abs=1e-3)
    for i, target in enumerate((step_u, -step_u, step_u)):
        s = xs[:, dyn.SPOOL + i] / target
        overshoot = s.max() - 1.0
        assert overshoot == pytest.approx(expected_overshoot, abs=2e-3)
        assert t[np.argmax(s)] == pytest.approx(math.pi / (wn * math.sqrt(1.0 - zeta**2)), abs=2e-3)
        # 2 % settling time ~ 4 / (zeta wn) = 61 ms; well settled after 0.2 s
        assert np.abs(s[t >= 0.2] - 1.0).max() < 2e-3
        assert s[-1] == pytest.approx(1.0, abs=1e-6)
        # the exact 2nd-order step response
        wd = wn * math.sqrt(1.0 - zeta**2)
        exact = 1.0 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1.0 - zeta**2) * np.sin(wd * t))
        assert np.abs(s - exact).max() < 1e-6


def test_spool_saturates_at_its_end_stops(plant):
    xs = simulate(plant.params, 0.0, 0.2, u=(1.0, -1.0, 1.0), load_holding_open=False)
    assert xs[:, dyn.SPOOL:dyn.SPOOL + 3].max() <= 1.0
    assert xs[:, dyn.SPOOL:dyn.SPOOL + 3].min() >= -1.0


def test_step_advances_time_and_reports_truth(plant):
    st = initial_state(plant.params, Q0 + (0.1,))
    nxt = step(plant.params, st, PlantInputs((0.0, 0.0, 0.0), False, 0.0, 0.0), DT, 10)
    assert nxt.t_s == pytest.approx(10 * DT)
    assert st.x[dyn.Q + 3] == 0.1  # input state untouched
    tr = truth(plant.params, st, heave_m=0.25)
    from crane_controller.kinematics import tool_point
    from hil.scenario.build import nominal_model

    tp = tool_point(nominal_model(plant.rig).geometry, *Q0)
    assert tr.tool_local == pytest.approx(tp, abs=1e-12)
    assert tr.tool_global == pytest.approx((tp[0], tp[1] + 0.25), abs=1e-12)
    lc = plant.rig.payload.com_distance_m
    # C = P + Lc [sin q4, -cos q4] (docs/conventions.md)
    assert tr.payload_global == pytest.approx((tp[0] + lc * math.sin(0.1), tp[1] + 0.25 - lc * math.cos(0.1)))


# --- sensors ---


def read(plant, noise, x, n=5, heave_accel=0.0):
    return [
        sense(plant.params, plant.rig.sensors, noise, k * 0.005, x, np.zeros(3), False, 0.0, heave_accel,
              (1.0,) * 6, 0.005)
        for k in range(n)
    ]


def test_same_seed_gives_identical_measurements(plant):
    x = initial_state(plant.params, Q0 + (0.2,)).x
    a = read(plant, SensorNoise(7, plant.rig.sensors), x)
    b = read(plant, SensorNoise(7, plant.rig.sensors), x)
    assert a == b


def test_different_seed_gives_different_measurements(plant):
    x = initial_state(plant.params, Q0 + (0.2,)).x
    a = read(plant, SensorNoise(7, plant.rig.sensors), x)
    b = read(plant, SensorNoise(8, plant.rig.sensors), x)
    for ma, mb in zip(a, b):
        assert ma.gyro_radps != mb.gyro_radps
        assert ma.specific_force_mps2 != mb.specific_force_mps2
        assert ma.piston_pressure_Pa != mb.piston_pressure_Pa
        assert ma.leg_lengths_m != mb.leg_lengths_m
        assert ma.encoder_counts == mb.encoder_counts  # encoders are exact up to their counts


def test_noise_off_gives_exact_encoder_quantized_angles(plant):
    spec = plant.rig.sensors
    q = (0.7391, 1.23456, 0.3333)
    st = initial_state(plant.params, q + (0.15,))
    x = st.x.copy()
    x[dyn.QD + 3] = 0.4
    (m,) = read(plant, SensorNoise(1, spec, enabled=False), x, n=1)
    cpr = spec.encoder_counts_per_rev / (2.0 * math.pi)
    counts = (round(q[0] * cpr), round(q[1] * cpr))
    assert m.encoder_counts == counts
    assert m.joint_angles_rad == (counts[0] / cpr, counts[1] / cpr)
    assert all(abs(m.joint_angles_rad[i] - q[i]) <= 0.5 / cpr + 1e-15 for i in range(2))
    res = spec.telescope_resolution_m
    assert m.telescope_m == pytest.approx(round(q[2] / res) * res, abs=1e-15)
    assert m.gyro_radps == 0.4
    assert m.piston_pressure_Pa == tuple(float(v) for v in x[dyn.PRESSURE:dyn.PRESSURE + 3])
    assert m.leg_lengths_m == (1.0,) * 6


def test_specific_force_at_rest_hanging_is_gravity_along_the_rod(plant):
    x = initial_state(plant.params, Q0 + (0.0,)).x
    (m,) = read(plant, SensorNoise(1, plant.rig.sensors, enabled=False), x, n=1)
    assert m.specific_force_mps2 == pytest.approx((0.0, dyn.GRAVITY_MPS2), abs=1e-9)
    # with noise on, the reading is g plus small noise and bias (sigma 0.02 m/s^2 each)
    noisy = read(plant, SensorNoise(3, plant.rig.sensors), x, n=50)
    f = np.array([mm.specific_force_mps2 for mm in noisy])
    np.testing.assert_allclose(f.mean(axis=0), (0.0, dyn.GRAVITY_MPS2), atol=0.1)


def test_specific_force_released_at_an_angle_gives_the_observers_static_reading(plant):
    """f_t = k g sin q4, f_r = g cos q4 at release: the estimator's first reading recovers q4 exactly."""
    from crane_controller import ControllerParams
    from crane_controller.estimator import ESTIMATE_UNSTARTED, estimate_step
    from hil.scenario.build import nominal_model

    model = nominal_model(plant.rig)
    q4 = math.radians(25.0)
    x = initial_state(plant.params, Q0 + (q4,)).x
    (m,) = read(plant, SensorNoise(1, plant.rig.sensors, enabled=False), x, n=1)
    est = estimate_step(model.payload, model.imu_distance_m, ControllerParams(model=model).estimator,
                        ESTIMATE_UNSTARTED, m.gyro_radps, *m.specific_force_mps2, (0.0, 0.0), 0.0, 0.005)
    assert est.q4_rad == pytest.approx(q4, abs=1e-9)
