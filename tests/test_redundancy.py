"""Weighted pseudo-inverse (10)-(12) and joint-limit avoidance (14)-(15), with the eq. (13) correction."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from crane_controller import ControllerParams
from crane_controller.kinematics import jacobian
from crane_controller.redundancy import (
    inverse_weights,
    joint_limit_cost,
    joint_limit_gradient,
    null_space_velocity,
    weighted_solve,
)
from hil.plant.params import load_rig
from hil.scenario.build import nominal_model

MODEL = nominal_model(load_rig())
GEOM = MODEL.geometry
DEFAULT = ControllerParams(model=MODEL)
W_INV = inverse_weights(DEFAULT.velocity_lower, DEFAULT.velocity_upper)
FAST = settings(max_examples=150, deadline=None)


def joints():
    return st.tuples(*(st.floats(GEOM.q_min[i], GEOM.q_max[i]) for i in range(3)))


def vec3(lim=1.0):
    return st.tuples(*(st.floats(-lim, lim) for _ in range(3)))


def weights():
    """W^-1 diagonals, from the default and random velocity ranges."""
    return st.one_of(
        st.just(W_INV),
        st.tuples(*(st.floats(0.05, 5.0) for _ in range(3))).map(lambda r: tuple(v * v for v in r)),
    )


def jmat(q):
    return np.array(jacobian(GEOM, *q)).reshape(2, 3)


# --- weights, eq. (10) ---


def test_inverse_weights_are_squared_velocity_ranges():
    assert inverse_weights((-0.5, -1.0, -0.35), (0.5, 1.0, 0.35)) == pytest.approx((1.0, 4.0, 0.49))
    assert inverse_weights((0.0, -2.0, 1.0), (3.0, 0.0, 1.5)) == pytest.approx((9.0, 4.0, 0.25))


@pytest.mark.parametrize(("lower", "upper"), [
    ((-1.0, -1.0, -1.0), (1.0, -1.0, 1.0)),  # equal
    ((-1.0, -1.0, 2.0), (1.0, 1.0, 1.0)),  # reversed
    ((-1.0, math.nan, -1.0), (1.0, 1.0, 1.0)),
])
def test_inverse_weights_rejects_lower_not_below_upper(lower, upper):
    with pytest.raises(ValueError, match=r"lower < upper"):
        inverse_weights(lower, upper)


# --- weighted pseudo-inverse, eqs. (11)-(12) ---


def reference_weighted_pinv(jac, w_inv):
    winv = np.diag(w_inv)
    return winv @ jac.T @ np.linalg.inv(jac @ winv @ jac.T)


@FAST
@given(joints(), weights())
def test_J_times_weighted_pseudo_inverse_is_identity(q, w_inv):
    jac = jacobian(GEOM, *q)
    cols = np.array([weighted_solve(jac, w_inv, 1.0, 0.0), weighted_solve(jac, w_inv, 0.0, 1.0)]).T  # 3x2 = J_W+
    np.testing.assert_allclose(jmat(q) @ cols, np.eye(2), atol=1e-10)
    np.testing.assert_allclose(cols, reference_weighted_pinv(jmat(q), w_inv), rtol=1e-9, atol=1e-10)


@FAST
@given(joints(), weights(), st.floats(-1, 1), st.floats(-1, 1), vec3(2.0))
def test_tool_velocity_is_met_for_any_null_space_input(q, w_inv, xd1, xd2, qd0):
    jac = jacobian(GEOM, *q)
    qd = np.array(weighted_solve(jac, w_inv, xd1, xd2, qd0))
    np.testing.assert_allclose(jmat(q) @ qd, [xd1, xd2], atol=1e-10)


@FAST
@given(joints(), weights(), st.floats(-1, 1), st.floats(-1, 1), vec3(2.0))
def test_null_space_term_moves_no_tool_point(q, w_inv, xd1, xd2, qd0):
    jac = jacobian(GEOM, *q)
    particular = np.array(weighted_solve(jac, w_inv, xd1, xd2))
    full = np.array(weighted_solve(jac, w_inv, xd1, xd2, qd0))
    self_motion = full - particular
    np.testing.assert_allclose(jmat(q) @ self_motion, [0.0, 0.0], atol=1e-10)
    # ... and it is (I - J_W+ J) qd0, eq. (12)
    jw = reference_weighted_pinv(jmat(q), w_inv)
    np.testing.assert_allclose(self_motion, (np.eye(3) - jw @ jmat(q)) @ np.array(qd0), atol=1e-9)


@FAST
@given(joints(), weights(), st.floats(-1, 1), st.floats(-1, 1),
       st.lists(st.floats(-3.0, 3.0), min_size=1, max_size=5))
def test_weighted_solution_has_least_weighted_norm(q, w_inv, xd1, xd2, coefficients):
    jac = jacobian(GEOM, *q)
    qd = np.array(weighted_solve(jac, w_inv, xd1, xd2))
    w = 1.0 / np.array(w_inv)
    best = qd @ (w * qd)
    basis = scipy.linalg.null_space(jmat(q))  # 3x1
    assert basis.shape == (3, 1)
    for c in coefficients:
        other = qd + c * basis[:, 0]
        np.testing.assert_allclose(jmat(q) @ other, [xd1, xd2], atol=1e-10)  # also a solution
        assert best <= other @ (w * other) + 1e-12 * (1 + best)


def test_unweighted_case_is_the_plain_pseudo_inverse_eq_7():
    q = (1.0, 0.8, 0.25)
    jac = jacobian(GEOM, *q)
    qd = weighted_solve(jac, (1.0, 1.0, 1.0), 0.3, -0.2)
    np.testing.assert_allclose(qd, np.linalg.pinv(jmat(q)) @ [0.3, -0.2], atol=1e-12)


SINGULAR_GEOM = dataclasses.replace(GEOM, link2_length_m=0.0)


@pytest.mark.parametrize("jac", [
    pytest.param(jacobian(SINGULAR_GEOM, 1.0, math.pi / 2, 0.0), id="zero-reach-folded-90deg"),
    pytest.param((1.0, 2.0, 3.0, 2.0, 4.0, 6.0), id="rank-1"),
    pytest.param((0.0,) * 6, id="zero"),
])
def test_weighted_solve_at_a_singular_jacobian_raises(jac):
    assert np.linalg.matrix_rank(np.array(jac).reshape(2, 3), tol=1e-9) < 2
    with pytest.raises(ValueError, match=r"singular"):
        weighted_solve(jac, W_INV, 0.1, 0.1)


# --- joint-limit cost, eqs. (14)-(15), and the corrected eq. (13) ---


def mid():
    return tuple(0.5 * (lo + hi) for lo, hi in zip(GEOM.q_min, GEOM.q_max))


def test_cost_is_zero_at_mid_range():
    assert joint_limit_cost(GEOM, mid()) == pytest.approx(0.0, abs=1e-15)
    assert joint_limit_gradient(GEOM, mid()) == pytest.approx((0.0, 0.0, 0.0), abs=1e-15)


@pytest.mark.parametrize("joint", [0, 1, 2])
@pytest.mark.parametrize("limit", ["q_min", "q_max"])
def test_cost_is_one_third_per_joint_at_a_limit(joint, limit):
    q = list(mid())
    q[joint] = getattr(GEOM, limit)[joint]
    assert joint_limit_cost(GEOM, tuple(q)) == pytest.approx(1.0 / 3.0, rel=1e-12)


def test_cost_is_one_with_every_joint_at_a_limit():
    assert joint_limit_cost(GEOM, GEOM.q_max) == pytest.approx(1.0, rel=1e-12)
    assert joint_limit_cost(GEOM, GEOM.q_min) == pytest.approx(1.0, rel=1e-12)
    q = (GEOM.q_min[0], GEOM.q_max[1], GEOM.q_min[2])
    assert joint_limit_cost(GEOM, q) == pytest.approx(1.0, rel=1e-12)


@FAST
@given(joints())
def test_gradient_equals_finite_differences_of_the_cost(q):
    h = 1e-6
    fd = []
    for k in range(3):
        qp, qm = list(q), list(q)
        qp[k] += h
        qm[k] -= h
        fd.append((joint_limit_cost(GEOM, tuple(qp)) - joint_limit_cost(GEOM, tuple(qm))) / (2 * h))
    np.testing.assert_allclose(joint_limit_gradient(GEOM, q), fd, rtol=1e-6, atol=1e-8)


def test_null_space_velocity_is_minus_k_w_inverse_gradient():
    q = (1.6, 0.3, 0.45)
    g = joint_limit_gradient(GEOM, q)
    qd0 = null_space_velocity(GEOM, W_INV, q, 0.5)
    assert qd0 == pytest.approx(tuple(-0.5 * w * gi for w, gi in zip(W_INV, g)), rel=1e-15)
    # descends: each component opposes its joint's offset from mid-range
    for qi, m, v in zip(q, mid(), qd0):
        assert v * (qi - m) < 0.0


@FAST
@given(joints(), weights(), st.floats(0.01, 2.0))
def test_null_space_step_never_raises_h_to_first_order(q, w_inv, gain):
    jac = jacobian(GEOM, *q)
    qd0 = null_space_velocity(GEOM, w_inv, q, gain)
    qd = np.array(weighted_solve(jac, w_inv, 0.0, 0.0, qd0))  # pure self-motion
    rate = np.dot(joint_limit_gradient(GEOM, q), qd)
    scale = gain * max(w_inv) * float(np.dot(joint_limit_gradient(GEOM, q), joint_limit_gradient(GEOM, q)))
    assert rate <= 1e-12 * (1.0 + scale)


@FAST
@given(joints(), st.floats(0.01, 2.0))
def test_small_euler_step_of_the_null_space_motion_does_not_raise_h(q, gain):
    dt = 1.0 / DEFAULT.rate_hz
    jac = jacobian(GEOM, *q)
    qd = weighted_solve(jac, W_INV, 0.0, 0.0, null_space_velocity(GEOM, W_INV, q, gain))
    q_next = tuple(q[i] + dt * qd[i] for i in range(3))
    assert joint_limit_cost(GEOM, q_next) <= joint_limit_cost(GEOM, q) + 1e-15
    # and it leaves the tool point where it was (to first order in dt)
    from crane_controller.kinematics import tool_point
    p0, p1 = np.array(tool_point(GEOM, *q)), np.array(tool_point(GEOM, *q_next))
    assert np.linalg.norm(p1 - p0) <= 10.0 * (dt * np.linalg.norm(qd)) ** 2 + 1e-14


def test_null_space_motion_from_near_a_limit_descends_to_a_constrained_minimum():
    from crane_controller.kinematics import tool_point
    q = (1.0, 0.5, GEOM.q_max[2] - 0.02)  # telescope near its end
    p_start = np.array(tool_point(GEOM, *q))

    def projected_gradient(qq):
        return abs(float(np.dot(joint_limit_gradient(GEOM, qq), scipy.linalg.null_space(jmat(qq))[:, 0])))

    h0, pg0 = joint_limit_cost(GEOM, q), projected_gradient(q)
    dt = 1.0 / DEFAULT.rate_hz
    h_prev = h0
    for _ in range(400):  # 2 s of pure self-motion
        qd = weighted_solve(jacobian(GEOM, *q), W_INV, 0.0, 0.0,
                            null_space_velocity(GEOM, W_INV, q, DEFAULT.null_space_gain))
        q = tuple(q[i] + dt * qd[i] for i in range(3))
        h = joint_limit_cost(GEOM, q)
        assert h <= h_prev + 1e-15
        h_prev = h
    assert h_prev < h0
    assert projected_gradient(q) < 0.1 * pg0
    assert q[2] < GEOM.q_max[2] - 0.02  # the telescope moved away from its end
    assert np.linalg.norm(np.array(tool_point(GEOM, *q)) - p_start) < 5e-3  # Euler drift only


def test_plain_gradient_descent_can_raise_h_when_w_is_not_scalar():
    """Why the W^-1 of the correction matters: -dh/dq projected by the W-projector can climb h."""
    found = False
    rng = np.random.default_rng(0)
    w_inv = (1.0, 100.0, 0.01)
    for _ in range(2000):
        q = tuple(rng.uniform(GEOM.q_min[i], GEOM.q_max[i]) for i in range(3))
        g = joint_limit_gradient(GEOM, q)
        qd_plain = np.array(weighted_solve(jacobian(GEOM, *q), w_inv, 0.0, 0.0, tuple(-v for v in g)))
        if np.dot(g, qd_plain) > 1e-9:
            found = True
            break
    assert found
