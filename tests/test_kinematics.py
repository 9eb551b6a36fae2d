"""Forward kinematics eqs. (2)-(3) and the Jacobian (6) of crane_controller.kinematics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from crane_controller.kinematics import jacobian, tool_point, tool_velocity
from hil.plant.params import load_rig
from hil.scenario.build import nominal_model

MODEL = nominal_model(load_rig())
GEOM = MODEL.geometry
FAST = settings(max_examples=200, deadline=None)


def joints():
    return st.tuples(
        *(st.floats(GEOM.q_min[i], GEOM.q_max[i], allow_nan=False, allow_infinity=False) for i in range(3))
    )


def test_reference_geometry_is_the_documented_rig():
    assert GEOM.link1_length_m == 1.0
    assert GEOM.link2_length_m == 0.6
    assert GEOM.q_min[2] == 0.0 and GEOM.q_max[2] == 0.5


# Hand-computed with L1 = 1.0, L2 = 0.6: x = L1 cos q1 + (L2 + q3) cos(q1 - q2), y = L1 sin q1 + (L2 + q3) sin(q1 - q2).
S2 = math.sqrt(2.0)
POSES = [
    ((0.0, 0.0, 0.0), (1.6, 0.0)),  # both links along x1
    ((math.pi / 2, 0.0, 0.5), (0.0, 2.1)),  # straight up, telescope out
    ((math.pi / 2, math.pi / 2, 0.0), (0.6, 1.0)),  # link 1 up, link 2 folded to horizontal
    ((math.pi / 3, math.pi / 3, 0.2), (0.5 + 0.8, math.sqrt(3.0) / 2.0)),  # link 2 horizontal, reach 0.8
    ((math.pi / 4, math.pi / 2, 0.4), (S2, 0.0)),  # link 2 at -45 deg, reach 1.0
    ((math.pi, 0.0, 0.0), (-1.6, 0.0)),
]


@pytest.mark.parametrize(("q", "expected"), POSES)
def test_tool_point_matches_eqs_2_3_at_hand_computed_poses(q, expected):
    x = tool_point(GEOM, *q)
    assert x == pytest.approx(expected, abs=1e-12)


@FAST
@given(joints())
def test_tool_point_reach_is_bounded_by_the_links(q):
    x = tool_point(GEOM, *q)
    reach = GEOM.link2_length_m + q[2]
    r = math.hypot(*x)
    assert r <= GEOM.link1_length_m + reach + 1e-12
    assert r >= abs(GEOM.link1_length_m - reach) - 1e-12
    # law of cosines at joint 2 (the fold q2)
    assert r * r == pytest.approx(GEOM.link1_length_m**2 + reach**2 + 2 * GEOM.link1_length_m * reach * math.cos(q[1]),
                                  rel=1e-12, abs=1e-12)


def numeric_jacobian(q, h=1e-6):
    jac = np.empty((2, 3))
    for k in range(3):
        qp, qm = list(q), list(q)
        qp[k] += h
        qm[k] -= h
        jac[:, k] = (np.array(tool_point(GEOM, *qp)) - np.array(tool_point(GEOM, *qm))) / (2 * h)
    return jac


@FAST
@given(joints())
def test_jacobian_equals_central_finite_differences(q):
    jac = np.array(jacobian(GEOM, *q)).reshape(2, 3)
    np.testing.assert_allclose(jac, numeric_jacobian(q), rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize(("q", "_"), POSES)
def test_jacobian_finite_differences_at_table_poses(q, _):
    jac = np.array(jacobian(GEOM, *q)).reshape(2, 3)
    np.testing.assert_allclose(jac, numeric_jacobian(q), rtol=1e-6, atol=1e-8)


def test_jacobian_is_row_major():
    # At q = (pi/2, pi/2, 0): link 1 up, link 2 along +x1. q3 slides along link 2 -> column 3 = (1, 0).
    j = jacobian(GEOM, math.pi / 2, math.pi / 2, 0.0)
    assert len(j) == 6
    assert (j[2], j[5]) == pytest.approx((1.0, 0.0), abs=1e-12)
    # q2 folds link 2 down: P moves by -reach in x2 per rad -> j22 = -0.6, j12 = 0
    assert (j[1], j[4]) == pytest.approx((0.0, -0.6), abs=1e-12)
    # q1 rotates everything: dP/dq1 = (-y_P, x_P) = (-1.0, 0.6)
    assert (j[0], j[3]) == pytest.approx((-1.0, 0.6), abs=1e-12)


@FAST
@given(joints(), st.tuples(*(st.floats(-2.0, 2.0) for _ in range(3))))
def test_tool_velocity_is_jacobian_times_joint_rates(q, qd):
    jac = jacobian(GEOM, *q)
    expected = np.array(jac).reshape(2, 3) @ np.array(qd)
    np.testing.assert_allclose(tool_velocity(jac, *qd), expected, rtol=1e-12, atol=1e-12)


@FAST
@given(joints(), st.tuples(*(st.floats(-1.0, 1.0) for _ in range(3))))
def test_tool_velocity_matches_the_motion_of_the_tool_point(q, qd):
    dt = 1e-6
    qp = [q[i] + qd[i] * dt for i in range(3)]
    qm = [q[i] - qd[i] * dt for i in range(3)]
    fd = (np.array(tool_point(GEOM, *qp)) - np.array(tool_point(GEOM, *qm))) / (2 * dt)
    np.testing.assert_allclose(tool_velocity(jacobian(GEOM, *q), *qd), fd, rtol=1e-6, atol=1e-8)
