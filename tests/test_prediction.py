"""The deck-motion predictor (crane_controller.prediction): analytic signals, noise, its start, its bad input, and its
place in the controller's input path (both hil sim loops give the same numbers with it on)."""
from __future__ import annotations

import math
import random

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from crane_controller import prediction as pr
from hil.config import ConfigError
from hil.scenario.build import build
from hil.scenario.schema import load_scenario
from hil.sim import compiled as sim_compiled

DT = 0.005


def signal_design(horizon_s=0.02, spacing=5, order=6, memory_s=20.0, min_fit_s=1.0) -> pr.SignalDesign:
    return pr.signal_design(horizon_s, spacing, order, memory_s, min_fit_s, DT)


def play(d: pr.SignalDesign, xs) -> list[float]:
    fit, out = pr.signal_start(d), []
    for x in xs:
        fit, y = pr.signal_step(d, fit, x)
        out.append(y)
    return out


def prediction_error(d: pr.SignalDesign, f, n: int, noise_m: float = 0.0, skip: int = 4000) -> tuple[float, float]:
    """RMS of (prediction - f a horizon ahead) and of (f now - f a horizon ahead), after `skip` periods."""
    rnd = random.Random(3)
    horizon = d.horizon_periods * d.horizon_fraction
    ys = play(d, [f(k * DT) + noise_m * rnd.gauss(0.0, 1.0) for k in range(n)])
    pred = [ys[k] - f((k + horizon) * DT) for k in range(skip, n)]
    none = [f(k * DT) - f((k + horizon) * DT) for k in range(skip, n)]
    rms = lambda v: math.sqrt(sum(e * e for e in v) / len(v))  # noqa: E731
    return rms(pred), rms(none)


def test_a_pure_sine_is_predicted_a_horizon_ahead():
    a, w = 0.03, 2.0 * math.pi / 2.5  # the rig's wave period at 1:10
    err, unpredicted = prediction_error(signal_design(), lambda t: a * math.sin(w * t + 0.3), 6000)
    assert unpredicted > 1e-3  # 20 ms of a 30 mm sine: 1.07 mm RMS
    assert err < 1e-6  # exact in principle (two taps span a sine's increments); the ridge leaves a trace


def test_a_sum_of_two_sines_is_predicted():
    f = lambda t: 0.03 * math.sin(2.0 * math.pi * t / 2.5) + 0.01 * math.sin(2.0 * math.pi * t / 1.3 + 1.0)  # noqa: E731
    err, unpredicted = prediction_error(signal_design(), f, 6000)
    assert err < 5e-3 * unpredicted  # 1.3 mm unpredicted, 1.5 um left (the ridge)


def test_noise_is_not_amplified_much_and_the_motion_still_predicted():
    noise = 5e-5  # the legs' feedback
    f = lambda t: 0.03 * math.sin(2.0 * math.pi * t / 2.5) + 0.01 * math.sin(2.0 * math.pi * t / 1.3 + 1.0)  # noqa: E731
    err, unpredicted = prediction_error(signal_design(), f, 8000, noise)
    assert err < 3.0 * noise and err < 0.1 * unpredicted


def test_a_fractional_horizon_adds_its_share_of_the_next_whole_periods_increment():
    whole, part = signal_design(horizon_s=0.01), signal_design(horizon_s=0.0075)
    assert (whole.horizon_periods, whole.horizon_fraction) == (2, 1.0)
    assert part.horizon_periods == 2 and part.horizon_fraction == pytest.approx(0.75)
    xs = [0.02 * math.sin(2.0 * math.pi * k * DT / 2.5) for k in range(3000)]
    full, share = play(whole, xs), play(part, xs)
    assert np.allclose(np.array(share) - xs, 0.75 * (np.array(full) - xs), rtol=0, atol=1e-15)


def test_it_passes_the_measurement_through_until_fitted_and_never_gives_nan():
    d = signal_design(min_fit_s=1.0)
    xs = [0.02 * math.sin(2.0 * math.pi * k * DT / 2.5) + 0.1 for k in range(600)]
    ys = play(d, xs)
    first_fit = d.window - 1 + (d.min_updates - 1) * d.tap_spacing_periods  # the sample of the min_updates-th fit
    assert ys[:first_fit] == xs[:first_fit]
    assert all(math.isfinite(y) for y in ys) and ys[first_fit + 1] != xs[first_fit + 1]


def test_a_non_finite_sample_passes_through_and_starts_the_fit_over():
    d = signal_design(min_fit_s=0.1)
    xs = [0.02 * math.sin(2.0 * math.pi * k * DT / 2.5) for k in range(400)]
    fit = pr.signal_start(d)
    for x in xs:
        fit, _ = pr.signal_step(d, fit, x)
    assert fit.updates > 0
    fit, y = pr.signal_step(d, fit, math.nan)
    assert math.isnan(y) and fit == pr.signal_start(d)
    fit, y = pr.signal_step(d, fit, 0.01)
    assert y == 0.01


@settings(max_examples=40, deadline=None)
@given(offset=st.floats(-0.2, 0.2), amplitude=st.floats(0.0, 0.05), period_s=st.floats(1.0, 20.0),
       phase=st.floats(0.0, 2.0 * math.pi), horizon_s=st.floats(0.001, 0.05))
def test_prediction_stays_finite_bounded_and_a_still_deck_passes_through_exactly(offset, amplitude, period_s, phase,
                                                                                 horizon_s):
    d = signal_design(horizon_s=horizon_s, min_fit_s=0.2)
    w = 2.0 * math.pi / period_s
    xs = [offset + amplitude * math.sin(w * k * DT + phase) for k in range(800)]
    ys = play(d, xs)
    assert all(math.isfinite(y) for y in ys)
    # The prediction changes the value by no more than the motion can in the horizon, with margin.
    reach = amplitude * w * (d.horizon_periods * DT) * 3.0 + 1e-12
    assert max(abs(y - x) for x, y in zip(xs, ys)) <= reach
    assert play(d, [offset] * 300) == [offset] * 300  # still (or statically offset): as it is, bit for bit


def test_axes_with_no_horizon_pass_through_and_the_others_are_predicted():
    d = pr.design((0.0, 0.01, 0.0), 5, 6, 20.0, 0.2, DT)
    state = pr.initial_state(d)
    for k in range(400):
        x = 0.02 * math.sin(2.0 * math.pi * k * DT / 2.5)
        deck = (x, x, x, 2.0 * x, 2.0 * x, 2.0 * x)
        state, out = pr.step(d, state, deck)
    assert out[0] == deck[0] and out[2] == deck[2] and out[3] == deck[3] and out[5] == deck[5]
    assert out[1] != deck[1] and out[4] != deck[4]


PREDICTED = ["controller.prediction='ar'", "controller.prediction_min_fit_s=0.5"]


@pytest.mark.parametrize("name, overrides", [
    ("paper-c-pitch-surge", ["duration_s=2.5", *PREDICTED]),  # the deck from the legs
    ("paper-c-pitch-mru-mid-grade", ["duration_s=2.5", *PREDICTED,
                                     "controller.prediction_horizon_s=[0.005, 0.0025, 0.0125]"]),  # from an MRU
])
def test_the_compiled_loop_plays_prediction_bit_for_bit_and_prediction_changes_the_run(name, overrides):
    from test_sim_compiled import assert_same_series, python_series

    setup = build(load_scenario(name, overrides))
    played = sim_compiled.run(setup)
    assert played is not None and setup.predictor is not None
    assert_same_series(python_series(setup), played[1])
    _, unpredicted = sim_compiled.run(build(load_scenario(name, overrides[:1])))
    assert not np.array_equal(unpredicted.tool_global_m, played[1].tool_global_m)
    assert unpredicted.deck_measured is None or np.array_equal(unpredicted.deck_measured, played[1].deck_measured)


def test_prediction_off_is_the_default_and_builds_no_predictor():
    assert build(load_scenario("vessel-head", ["duration_s=1"])).predictor is None


@pytest.mark.parametrize("overrides, key", [
    (["controller.prediction='kalman'"], "controller.prediction"),
    (["controller.prediction='ar'", "controller.prediction_horizon_s=[0.01, -0.005, 0.0]"],
     "controller.prediction_horizon_s"),
    (["controller.prediction='ar'", "controller.prediction_horizon_s=[0.01, 0.6, 0.0]"],
     "controller.prediction_horizon_s"),
    (["controller.prediction='ar'", "controller.prediction_horizon_s=[0.01, 0.01]"], "controller.prediction_horizon_s"),
    (["controller.prediction='ar'", "controller.prediction_tap_spacing_s=0.0075"], "controller.prediction_tap_spacing_s"),
    (["controller.prediction='ar'", "controller.prediction_order=0"], "controller.prediction_order"),
    (["controller.prediction='ar'", "controller.prediction_memory_s=0.0"], "controller.prediction_memory_s"),
])
def test_bad_prediction_input_is_one_line_naming_the_key(overrides, key):
    with pytest.raises(ConfigError) as info:
        build(load_scenario("vessel-head", ["duration_s=1", *overrides]))
    text = str(info.value)
    assert key in text and "\n" not in text


def test_review_compares_a_recordings_scenario_with_prediction_off_and_on(tmp_path, capsys):
    """`hil review --compare-prediction`: the recording's scenario played again off (its own numbers) and on."""
    from hil.cli.main import main
    from hil.sim.session import simulate

    simulate(load_scenario("paper-c-pitch-mru-mid-grade", ["duration_s=10.5"]), tmp_path / "r.mcap")
    assert main(["review", str(tmp_path / "r.mcap"), "--compare-prediction", "--quiet", "--out-dir",
                 str(tmp_path / "review")]) == 0
    rows = {line.split()[0]: line.split()[1:] for line in capsys.readouterr().out.splitlines()
            if line.startswith("C_motion_efficiency ")}
    recorded, off, on = (float(v) for v in rows["C_motion_efficiency"][-3:])
    assert recorded == off != on


@pytest.mark.parametrize("name", ["vessel-head-mru-high-grade", "vessel-head-mru-mid-grade"])
def test_prediction_leads_the_mrus_delay(name):
    """Noise off, what is left of the MRU's error is deterministic (its latency and output hold on pitch, its
    filter's lead on heave and surge): with the preset's pitch horizon the residual falls to a third or less."""
    from hil.sim.session import simulate

    residual = {}
    for mode in ("off", "ar"):
        m = simulate(load_scenario(name, ["plant.sensor_noise=false", "duration_s=15",
                                          f"controller.prediction='{mode}'"]), None).metrics
        residual[mode] = math.hypot(m["C_motion_residual_horizontal_mm"], m["C_motion_residual_vertical_mm"])
    assert residual["ar"] < 0.5 * residual["off"]  # measured: 0.69 -> 0.27 mm (high), 1.44 -> 0.46 mm (mid)
