"""Metrics on synthetic series with known answers."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hil.review.metrics import compute, pendulum_period_s, settle_time_s
from hil.review.series import SessionSeries
from hil.scenario.schema import PlatformSpec, Scenario, TaskSpec


R0 = (0.0, 0.25)  # the reference rig's joint 1 from the platform's centre


def series(t, q4=None, tool=None, heave=None, pose=None, tool_local=None):
    n = len(t)
    q = np.zeros((n, 4))
    if q4 is not None:
        q[:, 3] = q4
    tool = np.tile([1.0, 1.0], (n, 1)) if tool is None else tool
    heave = np.zeros(n) if heave is None else heave
    z = np.zeros(n)
    if pose is None:
        pose = np.zeros((n, 6))
        pose[:, 2] = heave
    local = tool - np.c_[z, heave] if tool_local is None else tool_local
    return SessionSeries(t, q, tool, local, heave, tool, z, z, z, q[:, 3], np.zeros((n, 3)), np.ones(n), pose, R0)


def test_pendulum_period_of_the_reference_payload():
    assert pendulum_period_s(0.5, 2.0, 0.005) == pytest.approx(2 * math.pi * math.sqrt(0.505 / (2.0 * 9.81 * 0.5)))
    assert pendulum_period_s(0.5, 2.0, 0.005) == pytest.approx(1.4256, abs=1e-3)


@pytest.mark.parametrize("values,threshold,expected", [
    ([5, 3, 0.5, 0.2, 0.1], 1.0, 2.0),
    ([0.5, 0.2, 0.1], 1.0, 0.0),
    ([5, 0.5, 2, 0.1, 0.1], 1.0, 3.0),
    ([5, 3, 2], 1.0, None),
])
def test_settle_time(values, threshold, expected):
    t = np.arange(len(values), dtype=float)
    assert settle_time_s(t, np.array(values, dtype=float), threshold) == expected


def test_decaying_swing_settles_when_the_envelope_crosses_one_degree():
    t = np.arange(0, 30, 0.005)
    period = 1.4
    decay = 0.5
    q4 = np.radians(45) * np.exp(-decay * t) * np.cos(2 * np.pi * t / period)
    m = compute(series(t, q4), Scenario(name="a"), period)
    envelope_crossing = math.log(45.0) / decay
    assert m["A_settle_time_s"] == pytest.approx(envelope_crossing, abs=period / 2)
    assert m["A_q4_peak_deg"] == pytest.approx(45.0)
    assert m["A_tool_excursion_max_m"] == pytest.approx(0.0, abs=1e-12)


def test_heave_efficiency_of_a_known_residual():
    t = np.arange(0, 60, 0.005)
    heave = 0.15 * np.sin(2 * np.pi * 0.2 * t)
    tool = np.c_[np.full_like(t, 1.2), 0.9 + 0.02 * heave]  # 2 % of the heave leaks through
    sc = Scenario(name="c", task=TaskSpec(kind="hold", point_m=(1.2, 0.9)),
                  platform=PlatformSpec(profile="sine", amplitude_m=0.15))
    m = compute(series(t, None, tool, heave), sc, 1.4)
    assert m["C_efficiency"] == pytest.approx(0.98, abs=1e-3)
    assert m["C_heave_rms_m"] == pytest.approx(0.15 / math.sqrt(2), rel=2e-3)


HOLD = (1.2, 0.9)


def held_scenario():
    return Scenario(name="c", task=TaskSpec(kind="hold", point_m=HOLD), platform=PlatformSpec(profile="sine"))


def test_motion_metric_of_pure_heave_is_the_heave_efficiency_vertically():
    t = np.arange(0, 60, 0.005)
    heave = 0.15 * np.sin(2 * np.pi * 0.2 * t)
    tool = np.c_[1.2 + 0.0004 * np.cos(2 * np.pi * 0.2 * t), 0.9 + 0.02 * heave]
    m = compute(series(t, None, tool, heave), held_scenario(), 1.4)
    assert m["C_motion_efficiency_vertical"] == pytest.approx(m["C_efficiency"], rel=1e-12)
    assert m["C_motion_deviation_rms_m"] == pytest.approx(m["C_heave_rms_m"], rel=1e-12)
    # no horizontal deck motion: no horizontal efficiency, its residual in mm instead
    assert m["C_motion_efficiency_horizontal"] is None
    assert m["C_motion_residual_horizontal_mm"] == pytest.approx(0.4 / math.sqrt(2), rel=2e-3)
    assert m["C_motion_out_of_plane_rms_mm"] == 0.0


def rigid_tool_w(point_deck, pose):
    """Where a point fixed on the deck (deck axes, from joint 1) is in W, by pose.py's rigid transform."""
    import platform_motion as pm

    out = []
    for row in pose:
        r = np.array(pm.rotation_matrix(row[3], row[4], row[5]))
        a = np.array([point_deck[0] + R0[0], 0.0, point_deck[1] + R0[1]])
        w = row[:3] + r @ a - np.array([R0[0], 0.0, R0[1]])
        out.append((w[0], w[2], w[1]))
    return np.array(out)


def test_motion_metric_of_a_pitching_surging_deck_scores_the_uncompensated_crane_zero_and_a_held_tool_one():
    t = np.arange(0, 40, 0.01)
    pose = np.zeros((len(t), 6))
    pose[:, 0] = 0.1 * np.sin(2 * np.pi * 0.1 * t)  # surge
    pose[:, 2] = 0.15 * np.sin(2 * np.pi * 0.2 * t)  # heave
    pose[:, 4] = math.radians(2.0) * np.sin(2 * np.pi * 0.1 * t + 0.3)  # pitch
    riding = rigid_tool_w(HOLD, pose)  # joints fixed at the reference in the deck frame: carried by the deck
    sc = held_scenario()
    uncompensated = compute(series(t, None, riding[:, :2], pose[:, 2], pose, np.tile(HOLD, (len(t), 1))), sc, 1.4)
    assert uncompensated["C_motion_efficiency"] == pytest.approx(0.0, abs=1e-9)
    assert uncompensated["C_motion_efficiency_horizontal"] == pytest.approx(0.0, abs=1e-9)
    assert uncompensated["C_motion_efficiency_vertical"] == pytest.approx(0.0, abs=1e-9)
    d = riding[:, :2] - HOLD
    late = t >= 10.0
    assert uncompensated["C_motion_deviation_rms_m"] == pytest.approx(
        math.sqrt(np.mean(np.sum(d[late] ** 2, axis=1))), rel=1e-9)
    # held in W but for 1 % of D left in x only
    held = np.asarray(HOLD) + np.c_[0.01 * d[:, 0], np.zeros(len(t))]
    m = compute(series(t, None, held, pose[:, 2], pose, np.tile(HOLD, (len(t), 1))), sc, 1.4)
    assert m["C_motion_efficiency_horizontal"] == pytest.approx(0.99, abs=1e-9)
    assert m["C_motion_efficiency_vertical"] == pytest.approx(1.0, abs=1e-12)
    assert 0.99 < m["C_motion_efficiency"] < 1.0
    assert m["C_motion_out_of_plane_rms_mm"] == pytest.approx(0.0, abs=1e-9)  # pitch and surge stay in the plane


def test_out_of_plane_motion_is_reported_apart_by_the_rigid_transform():
    t = np.arange(0, 40, 0.01)
    pose = np.zeros((len(t), 6))
    pose[:, 1] = 0.02 * np.sin(2 * np.pi * 0.1 * t)  # sway
    pose[:, 3] = math.radians(1.0) * np.sin(2 * np.pi * 0.1 * t + 1.0)  # roll
    pose[:, 5] = math.radians(0.5) * np.sin(2 * np.pi * 0.07 * t)  # yaw
    tool = np.tile(HOLD, (len(t), 1))
    m = compute(series(t, None, tool, None, pose, tool), held_scenario(), 1.4)
    y = rigid_tool_w(HOLD, pose)[:, 2]
    assert m["C_motion_out_of_plane_rms_mm"] == pytest.approx(1000 * math.sqrt(np.mean(y[t >= 10.0] ** 2)), rel=1e-9)
    assert m["C_motion_out_of_plane_rms_mm"] > 10.0


def test_line_deviation_is_the_perpendicular_distance():
    t = np.arange(0, 10, 0.01)
    start, end = np.array([1.0, 1.0]), np.array([1.4, 0.7])
    d = (end - start) / np.linalg.norm(end - start)
    normal = np.array([-d[1], d[0]])
    s = np.clip((t - 2) / 5, 0, 1)[:, None]
    bump = 0.003 * np.sin(np.pi * np.clip((t - 2) / 5, 0, 1))[:, None]
    tool = start + s * (end - start) + bump * normal
    sc = Scenario(name="b", task=TaskSpec(kind="line", point_m=(1.0, 1.0), end_m=(1.4, 0.7)))
    m = compute(series(t, None, tool), sc, 1.4)
    assert m["B_line_deviation_max_m"] == pytest.approx(0.003, rel=1e-3)
    assert m["B_line_deviation_rms_m"] == pytest.approx(0.003 / math.sqrt(2), rel=2e-2)


def test_an_empty_recording_gets_a_clear_error_not_an_index_error():
    from hil.review.metrics import NoSamplesError

    sc = Scenario(name="c", task=TaskSpec(kind="hold", point_m=(1.2, 0.9)))
    with pytest.raises(NoSamplesError, match="no control period"):
        compute(series(np.zeros(0)), sc, 1.4)
