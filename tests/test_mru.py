"""The simulated MRU (hil.plant.mru): its filter, noise, timing and lever arm; its ceiling; its bad input."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hil.config import ConfigError
from hil.messages import PlantMeasurement, codec
from hil.plant import mru
from hil.plant.params import load_rig
from hil.plant.sensors import NoiseStream
from hil.review.motion import deck_deviation, pose_error_at_tool
from hil.scenario.build import build
from hil.scenario.schema import load_scenario

DT = 0.005
RIG = load_rig()


def params(preset="high-grade", **changes) -> mru.MruParams:
    return dataclasses.replace(mru.rig_params(RIG.mru, preset, DT, RIG.geometry.base_offset_m), **changes)


def test_presets_are_the_rig_files_figures_froude_scaled():
    hi, full = params(), RIG.mru.high_grade
    assert hi.heave_noise_m == pytest.approx(full.heave_noise_m / 10.0)
    assert hi.heave_corner_period_s == pytest.approx(full.heave_corner_period_s / math.sqrt(10.0))
    assert hi.heave_error_time_constant_s == pytest.approx(full.heave_error_time_constant_s / math.sqrt(10.0))
    assert hi.angle_noise_rad == pytest.approx(math.radians(full.angle_noise_deg))  # angles unchanged
    assert hi.heave_noise_fraction == full.heave_noise_fraction
    assert (hi.output_every, hi.latency_periods) == (1, 1)
    assert (params("mid-grade").output_every, params("mid-grade").latency_periods) == (2, 2)


def sine_response(p: mru.MruParams, period_s: float, n_periods: int = 12) -> tuple[float, float]:
    """Gain and phase (rad) of the MRU's heave to a pure heave sine, noise off, latency 0."""
    model = mru.MruModel(dataclasses.replace(p, latency_periods=0), DT)
    w = 2 * math.pi / period_s
    n = int(round(n_periods * period_s / DT))
    t = np.arange(n) * DT
    out = np.array([model.sample(mru.DeckTruth(0.0, math.sin(w * tk), 0.0, 0.0, w * math.cos(w * tk), 0.0)).heave_m
                    for tk in t])
    last = t >= t[-1] - 4 * period_s  # after the start transient
    basis = np.column_stack([np.sin(w * t[last]), np.cos(w * t[last])])
    (a, b), *_ = np.linalg.lstsq(basis, out[last], rcond=None)
    return math.hypot(a, b), math.atan2(b, a)


@pytest.mark.parametrize("period_ratio", [0.2, 1.0, 3.0])
def test_the_heave_filter_is_the_2nd_order_butterworth_high_pass(period_ratio):
    """At wave periods it leads and loses amplitude as s^2 / (s^2 + sqrt(2) wc s + wc^2) says (bilinear: to 1e-3)."""
    p = params(heave_corner_period_s=2.0)
    period = 2.0 * period_ratio
    gain, phase = sine_response(p, period, n_periods=max(12, int(20 / period)))
    s = 1j * 2 * math.pi / period
    wc = 2 * math.pi / 2.0
    h = s * s / (s * s + math.sqrt(2) * wc * s + wc * wc)
    assert gain == pytest.approx(abs(h), abs=2e-3)
    assert phase == pytest.approx(np.angle(h), abs=2e-3)


def test_latency_and_output_rate_hold_the_reading():
    p = params("mid-grade", heave_corner_period_s=1e9)  # a filter that passes all: the reading is the input
    model = mru.MruModel(p, DT)
    readings = [model.sample(mru.DeckTruth(0.0, 0.001 * k, 0.0, 0.0, 0.0, 0.0)).heave_m for k in range(12)]
    # output every 2 periods (at k = 0, 2, 4, ...), delivered 2 periods late; tick 0's before that
    expected = [0.0, 0.0, 0.0, 0.0, 0.002, 0.002, 0.004, 0.004, 0.006, 0.006, 0.008, 0.008]
    assert readings == pytest.approx(expected, abs=1e-9)


def test_heave_noise_is_x_m_or_y_percent_of_the_amplitude_whichever_is_larger():
    tau = 0.05  # a fast error: many independent samples in a short run
    for amplitude, expected in ((0.0, 0.005), (0.01, 0.005), (0.4, 0.05 * 0.4)):
        p = params(heave_corner_period_s=1e9, latency_periods=0, heave_rms_window_s=2.0, heave_error_time_constant_s=tau)
        model = mru.MruModel(p, DT, NoiseStream(5, "mru"))
        n = int(600 * tau / DT)
        w = 2 * math.pi / 1.0
        errors = [model.sample(mru.DeckTruth(0.0, amplitude * math.sin(w * k * DT), 0.0, 0.0, 0.0, 0.0)).heave_m
                  - amplitude * math.sin(w * k * DT) for k in range(n)]
        sigma = float(np.std(errors[len(errors) // 10:]))
        assert sigma == pytest.approx(expected, rel=0.15), (amplitude, sigma)


finite = st.floats(-0.3, 0.3, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(surge=finite, heave=finite, pitch=st.floats(-0.1, 0.1), rates=st.tuples(finite, finite, finite),
       lever=st.tuples(st.floats(-2, 2), st.floats(-1, 1)))
def test_a_perfect_reading_moved_by_the_lever_arm_is_the_deck(surge, heave, pitch, rates, lever):
    """Rigid body there and back: the MRU's point motion, moved with its (exact) angle, is the rotation centre's."""
    p = params(lever_arm_m=lever)
    truth = mru.DeckTruth(surge, heave, pitch, *rates)
    x, z, xd, zd = mru.point_motion(truth, p.mru_offset_m)
    back = mru.deck_from_reading((x, z, pitch, xd, zd, rates[2]), p)
    assert back == pytest.approx((surge, heave, -pitch, rates[0], rates[1], -rates[2]), abs=1e-12)


def test_an_angle_error_becomes_a_position_error_through_the_lever_arm():
    p = params(lever_arm_m=(-2.0, 0.0), base_offset_m=(0.0, 0.0))
    error = 1e-3  # rad of pitch, nothing else wrong
    moved = mru.deck_from_reading((0.0, 0.0, error, 0.0, 0.0, 0.0), p)
    assert moved[1] == pytest.approx(-2.0 * math.sin(error), rel=1e-9)  # the 2 m lever turns it into heave


def test_the_pose_error_at_the_tool_is_zero_for_a_true_pose_and_the_heave_error_for_a_heave_error():
    rng = np.random.default_rng(1)
    pose = np.zeros((50, 6))
    pose[:, 0], pose[:, 2], pose[:, 4] = rng.normal(0, 0.1, 50), rng.normal(0, 0.1, 50), rng.normal(0, 0.03, 50)
    truth = np.column_stack([pose[:, 0], pose[:, 2], -pose[:, 4]])
    ref, r0 = np.array([1.2, 0.9]), (0.0, 0.25)
    assert np.max(np.abs(pose_error_at_tool(ref, pose, truth, r0))) < 1e-12
    off = truth + np.array([0.0, 0.01, 0.0])
    assert pose_error_at_tool(ref, pose, off, r0) == pytest.approx(np.tile([0.0, -0.01], (50, 1)), abs=1e-12)
    # no compensation at all (the measured pose level and still) is the deck's deviation D itself
    assert pose_error_at_tool(ref, pose, np.zeros((50, 3)), r0) == pytest.approx(deck_deviation(ref, pose, r0), abs=1e-12)


def test_the_reading_round_trips_through_plant_measurement():
    setup = build(load_scenario("paper-c-pitch-mru-high-grade", ["duration_s=1"]))
    from hil.sim.loop import make_noise

    noise = make_noise(setup)
    reading = tuple(noise.mru.sample(mru.DeckTruth(0.01, 0.02, 0.003, 0.1, 0.2, 0.03)))
    from hil.plant.sensors import Measurement

    m = Measurement(0.5, (1, 2), (0.1, 0.2), 0.25, 0.0, (0.0, 9.8), (1e6, 2e6, 3e6), (1.0,) * 6, reading)
    payload = codec.plant_measurement(codec.header(0.5, 3, "b", 0, "plant/measurement"), m, "ARMED")
    msg = PlantMeasurement.FromString(payload)
    assert codec.measurement_from(msg, payload).mru == reading == codec.measurement_of(msg).mru
    old = PlantMeasurement.FromString(payload)
    del old.mru[:]
    assert all(math.isnan(v) for v in codec.measurement_of(old).mru)  # a schema-5 message: no MRU


@pytest.mark.parametrize("overrides, key", [
    (["platform.mru_preset='low-grade'"], "platform.mru_preset"),
    (["rig.mru.high_grade.heave_noise_m=-0.01"], "mru.high_grade.heave_noise_m"),
    (["rig.mru.high_grade.angle_noise_deg=-1.0"], "mru.high_grade.angle_noise_deg"),
    (["rig.mru.high_grade.latency_s=0.003"], "rig.mru.high_grade.latency_s"),
    (["rig.mru.high_grade.output_period_s=0.0075"], "rig.mru.high_grade.output_period_s"),
    (["plant.mru_grade_heave=true"], "plant"),
])
def test_bad_mru_input_is_one_line_naming_the_key(overrides, key):
    with pytest.raises(ConfigError) as info:
        build(load_scenario("paper-c-pitch-mru-high-grade", overrides))
    text = str(info.value)
    assert key in text and "\n" not in text


def test_noise_off_leaves_the_filter_and_the_delay_and_draws_nothing():
    setup = build(load_scenario("paper-c-pitch-mru-high-grade", ["plant.sensor_noise=false"]))
    from hil.sim.loop import make_noise

    model = make_noise(setup).mru
    assert model.stream is None and model.pitch_bias_rad == 0.0
    truth = mru.DeckTruth(0.0, 0.0, 0.01, 0.0, 0.0, 0.0)
    assert model.sample(truth).pitch_rad == 0.01


def test_a_recording_gives_review_the_deck_the_controller_took_from_the_mru(tmp_path):
    """The recorded plant/measurement's MRU, moved again by hil review, is the compiled loop's deck bit for bit."""
    from hil.review.series import load_session
    from hil.sim import compiled as sim_compiled
    from hil.sim.session import simulate

    loaded = load_scenario("paper-c-pitch-mru-mid-grade", ["duration_s=1.0"])
    simulate(loaded, tmp_path / "mru.mcap")
    series, *_ = load_session(tmp_path / "mru.mcap")
    _, played = sim_compiled.run(build(loaded))
    assert series.deck_measured is not None and np.array_equal(series.deck_measured, played.deck_measured)


def test_a_measurement_without_the_mru_the_scenario_reads_is_refused_in_one_line():
    from hil.plant import model as plant_model
    from hil.sim.loop import MissingMruReading, controller_inputs, make_noise, sense_period

    setup = build(load_scenario("paper-c-pitch-mru-high-grade", ["duration_s=1"]))
    state = plant_model.initial_state(setup.plant_packed, setup.initial_q)
    meas = sense_period(setup, make_noise(setup), 0.0, state, (0.0,) * 3, True, 0.0, 0.0, (1.0,) * 6)  # no truth
    with pytest.raises(MissingMruReading, match="no MRU reading") as info:
        controller_inputs(setup, 7, 0.035, meas, 0.0, 0.0)
    assert "\n" not in str(info.value)
