"""Metrics on synthetic series with known answers."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hil.review.metrics import compute, pendulum_period_s, settle_time_s
from hil.review.series import SessionSeries
from hil.scenario.schema import PlatformSpec, Scenario, TaskSpec


def series(t, q4=None, tool=None, heave=None):
    n = len(t)
    q = np.zeros((n, 4))
    if q4 is not None:
        q[:, 3] = q4
    tool = np.tile([1.0, 1.0], (n, 1)) if tool is None else tool
    heave = np.zeros(n) if heave is None else heave
    z = np.zeros(n)
    return SessionSeries(t, q, tool, tool - np.c_[z, heave], heave, tool, z, z, z, q[:, 3], np.zeros((n, 3)), np.ones(n))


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
