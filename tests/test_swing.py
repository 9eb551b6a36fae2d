"""Swing damping: pendulum state space (29)-(30), LQR (31), the 4-state default form, swing_step."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg

from crane_controller import ControllerParams
from crane_controller.model import GRAVITY_MPS2, PayloadModel
from crane_controller.swing import (
    SWING_REST,
    SwingState,
    lqr_gain,
    offset_pendulum_state_space,
    pendulum_state_space,
    swing_step,
)
from hil.plant.params import load_rig
from hil.scenario.build import nominal_model

MODEL = nominal_model(load_rig())
PAYLOAD = MODEL.payload
DEFAULT = ControllerParams(model=MODEL)


def test_reference_payload_numbers():
    assert PAYLOAD == PayloadModel(0.5, 2.0, 0.005, pytest.approx(0.04451))
    assert PAYLOAD.inertia_pivot_kgm2 == pytest.approx(0.005 + 2.0 * 0.25)


def test_pendulum_state_space_matches_eqs_29_30_for_the_reference_payload():
    a, b = pendulum_state_space(PAYLOAD)
    jp = 0.505  # J_C + m Lc^2 = 0.005 + 2.0 * 0.5^2
    np.testing.assert_allclose(a, [[0.0, 1.0], [-2.0 * 9.81 * 0.5 / jp, -0.04451 / jp]], rtol=1e-14)
    np.testing.assert_allclose(b, [[0.0], [-2.0 * 0.5 / jp]], rtol=1e-14)
    assert b.shape == (2, 1)  # a column (correction to eq. 30)
    np.testing.assert_allclose(a, [[0.0, 1.0], [-19.425742574, -0.0881386139]], rtol=1e-9)
    np.testing.assert_allclose(b[:, 0], [0.0, -1.980198020], rtol=1e-9)


def test_reference_free_swing_has_the_documented_period_and_damping():
    a, _ = pendulum_state_space(PAYLOAD)
    lam = np.linalg.eigvals(a)
    wn = abs(lam[0])
    zeta = -lam[0].real / wn
    assert zeta == pytest.approx(0.01, rel=1e-3)
    assert 2 * math.pi / wn == pytest.approx(1.43, abs=0.01)


def test_offset_state_space_embeds_the_pendulum_and_a_double_integrator():
    a2, b2 = pendulum_state_space(PAYLOAD)
    a, b = offset_pendulum_state_space(PAYLOAD)
    expected_a = np.zeros((4, 4))
    expected_a[0, 1] = 1.0
    expected_a[2:, 2:] = a2
    np.testing.assert_array_equal(a, expected_a)
    np.testing.assert_array_equal(b, np.array([[0.0], [1.0], [b2[0, 0]], [b2[1, 0]]]))
    ctrb = np.hstack([np.linalg.matrix_power(a, k) @ b for k in range(4)])
    assert np.linalg.matrix_rank(ctrb) == 4


def scipy_gain(a, b, q_diag, r):
    q = np.diag(q_diag)
    rr = np.array([[r]])
    p = scipy.linalg.solve_continuous_are(a, b, q, rr)
    return (np.linalg.solve(rr, b.T @ p)).ravel()


PAPER_CASES = [DEFAULT.paper_lqr_q + (DEFAULT.paper_lqr_r,), (1.0, 1.0, 1.0), (100.0, 0.1, 0.01), (0.5, 5.0, 10.0)]
LQR4_CASES = [DEFAULT.lqr4_q + (DEFAULT.lqr4_r,), (1.0, 1.0, 1.0, 1.0, 1.0), (10.0, 0.1, 50.0, 2.0, 0.1)]


@pytest.mark.parametrize("case", PAPER_CASES)
@pytest.mark.parametrize("payload", [PAYLOAD, dataclasses.replace(PAYLOAD, mass_kg=2.2, damping_Nms=0.0)],
                         ids=["reference", "heavier-undamped"])
def test_paper_lqr_gain_equals_scipy_care(case, payload):
    a, b = pendulum_state_space(payload)
    k = lqr_gain(a, b, case[:2], case[2])
    assert len(k) == 2
    np.testing.assert_allclose(k, scipy_gain(a, b, case[:2], case[2]), rtol=1e-6, atol=1e-9)
    closed = a - b @ np.array([k])
    assert np.all(np.linalg.eigvals(closed).real < 0.0)


@pytest.mark.parametrize("case", LQR4_CASES)
def test_lqr4_gain_equals_scipy_care(case):
    a, b = offset_pendulum_state_space(PAYLOAD)
    k = lqr_gain(a, b, case[:4], case[4])
    assert len(k) == 4
    np.testing.assert_allclose(k, scipy_gain(a, b, case[:4], case[4]), rtol=1e-6, atol=1e-9)
    closed = a - b @ np.array([k])
    assert np.all(np.linalg.eigvals(closed).real < 0.0)


def test_lqr_damps_the_swing_much_faster_than_free_damping():
    a, b = pendulum_state_space(PAYLOAD)
    k = lqr_gain(a, b, DEFAULT.paper_lqr_q, DEFAULT.paper_lqr_r)
    free = np.linalg.eigvals(a).real.max()
    closed = np.linalg.eigvals(a - b @ np.array([k])).real.max()
    assert closed < 5.0 * free  # both negative: at least 5x the decay rate


def test_swing_step_off_returns_rest():
    state = SwingState(0.3, -0.1, 2.0)
    assert swing_step("off", (1.0, 2.0, 3.0, 4.0), state, 0.5, -1.0, 0.005) == SWING_REST
    assert SWING_REST == SwingState(0.0, 0.0, 0.0)


def test_swing_step_paper_integrates_i_ss_eq_31_32():
    k = (3.0, 0.5)
    state = SwingState(0.1, 0.0, 0.0)
    out = swing_step("paper", k, state, 0.2, -0.4, 0.01)
    accel = -(3.0 * 0.2 + 0.5 * -0.4)
    assert out.accel_mps2 == pytest.approx(accel)
    assert out.velocity_mps == pytest.approx(0.1 + accel * 0.01)
    assert out.offset_m == 0.0


def test_swing_step_lqr4_uses_offset_and_velocity_semi_implicitly():
    k = (1.0, 2.0, 3.0, 4.0)
    state = SwingState(0.1, 0.05, 0.0)
    out = swing_step("lqr4", k, state, 0.2, -0.4, 0.01)
    accel = -(1.0 * 0.05 + 2.0 * 0.1 + 3.0 * 0.2 + 4.0 * -0.4)
    assert out.accel_mps2 == pytest.approx(accel)
    assert out.velocity_mps == pytest.approx(0.1 + accel * 0.01)
    assert out.offset_m == pytest.approx(0.05 + out.velocity_mps * 0.01)


@pytest.mark.parametrize("mode", ["paper", "lqr4"])
def test_swing_step_on_the_linear_pendulum_brings_it_to_rest(mode):
    """Discrete loop at the controller rate: linear pendulum (27) driven by i_ss from swing_step."""
    a, b = pendulum_state_space(PAYLOAD)
    if mode == "paper":
        k = lqr_gain(a, b, DEFAULT.paper_lqr_q, DEFAULT.paper_lqr_r)
    else:
        a4, b4 = offset_pendulum_state_space(PAYLOAD)
        k = lqr_gain(a4, b4, DEFAULT.lqr4_q, DEFAULT.lqr4_r)
    dt = 1.0 / DEFAULT.rate_hz
    ad = scipy.linalg.expm(a * dt)
    bd = np.linalg.solve(a, (ad - np.eye(2)) @ b)  # zero-order hold
    x = np.array([math.radians(10.0), 0.0])
    sw = SWING_REST
    for _ in range(int(20.0 / dt)):
        sw = swing_step(mode, k, sw, x[0], x[1], dt)
        x = ad @ x + bd[:, 0] * sw.accel_mps2
    assert abs(x[0]) < math.radians(0.05)
    if mode == "lqr4":
        assert abs(sw.offset_m) < 1e-3 and abs(sw.velocity_mps) < 1e-3
