"""Ship to ship's relative-position sensor (hil.plant.relative_sensor, [target] sensor): its noise statistics with a
fixed seed, the latency a shift of exactly N periods, the hold between outputs, the rig file's presets Froude-scaled,
bad config refused in one line naming the key, the sensor's path with nothing to add equal to "truth" bit for bit,
and one preset played alike by `hil sim`'s two loops, a lockstep `hil run` and `hil replay --controller`; the
controller's lead of the sensor (target.lead) exact on a point at constant velocity, within a age^2 / 2 at constant
acceleration, and "off" the sensor's output unchanged."""
from __future__ import annotations

import math

import numpy as np
import pytest
from test_services_lockstep import DATA_FIELDS, fields, run_hil, same

from hil.config import ConfigError
from hil.plant import relative_sensor
from hil.plant.params import load_rig
from hil.plant.relative_sensor import RelativeSensorModel, RelativeSensorParams
from hil.plant.sensors import NoiseStream
from hil.scenario.build import build
from hil.scenario.schema import load_scenario

DT = 0.005


def _params(noise=(0.0, 0.0), bias=0.0, velocity=0.0, every=1, latency=0) -> RelativeSensorParams:
    return RelativeSensorParams(noise, bias, velocity, every, latency)


def _truth(k: int) -> tuple[float, ...]:
    """A point moving on a line, every component distinct per period (so a shift or a hold shows)."""
    return (1e-3 * k, -2e-3 * k, 0.1 + k, 0.2 - k, 3.0 * k, -4.0 * k)


def _play(model: RelativeSensorModel, n: int) -> list:
    return [model.sample(_truth(k)) for k in range(n)]


def test_the_errors_are_white_noise_about_a_constant_bias_with_the_presets_sigmas():
    p = _params(noise=(0.002, 0.004), bias=0.003, velocity=0.01)
    n = 20000
    model = RelativeSensorModel(p, NoiseStream(7, "target_sensor"))
    out = np.array(_play(model, n))
    err = out - np.array([_truth(k) for k in range(n)])
    for axis, sigma in ((0, 0.002), (1, 0.004), (2, 0.01), (3, 0.01)):
        e = err[:, axis] - (model.bias_m[axis] if axis < 2 else 0.0)
        assert abs(e.mean()) < 4.0 * sigma / math.sqrt(n), axis  # about the bias, no other offset
        assert abs(e.std() / sigma - 1.0) < 0.03, axis  # 20000 samples: the sigma within 3 %
        assert abs(np.corrcoef(e[:-1], e[1:])[0, 1]) < 0.03, axis  # white: no correlation period to period
    assert np.array_equal(err[:, 4:], np.zeros((n, 2)))  # the acceleration is not measured: passed through
    # the bias is one draw per run, sigma as given: across many seeds
    biases = np.array([RelativeSensorModel(p, NoiseStream(seed, "target_sensor")).bias_m for seed in range(2000)])
    assert np.all(np.abs(biases.mean(axis=0)) < 4.0 * 0.003 / math.sqrt(2000))
    assert np.all(np.abs(biases.std(axis=0) / 0.003 - 1.0) < 0.05)


def test_the_latency_shifts_the_measurement_by_exactly_its_periods():
    n = 200
    prompt = _play(RelativeSensorModel(_params((0.002, 0.004), 0.003, 0.01), NoiseStream(3, "target_sensor")), n)
    for latency in (1, 3, 7):
        late = _play(RelativeSensorModel(_params((0.002, 0.004), 0.003, 0.01, latency=latency),
                                         NoiseStream(3, "target_sensor")), n)
        assert late[:latency] == [None] * latency  # nothing before the first output has arrived
        assert late[latency:] == prompt[:n - latency]  # the same noisy outputs, exactly N periods later


def test_between_outputs_the_last_one_is_held():
    n = 100
    for every, latency in ((1, 0), (4, 0), (6, 3)):
        out = _play(RelativeSensorModel(_params(every=every, latency=latency)), n)
        for k in range(latency, n):
            assert out[k] == _truth(every * ((k - latency) // every)), (every, latency, k)


def test_the_presets_are_froude_scaled_from_the_rig_file():
    spec = load_rig().target_sensor
    for preset in relative_sensor.PRESETS:
        full = getattr(spec, relative_sensor.preset_key(preset))
        p = relative_sensor.rig_params(spec, preset, DT)
        assert p.position_noise_m == pytest.approx((full.position_noise_horizontal_m / 10.0,
                                                    full.position_noise_vertical_m / 10.0), rel=1e-12)
        assert p.position_bias_sigma_m == pytest.approx(full.position_bias_sigma_m / 10.0, rel=1e-12)
        assert p.velocity_noise_mps == pytest.approx(full.velocity_noise_mps / math.sqrt(10.0), rel=1e-12)
        assert p.output_every * DT == pytest.approx(full.output_period_s)
        assert p.latency_periods * DT == pytest.approx(full.latency_s)
    dgps = relative_sensor.rig_params(spec, "rel-dgps", DT)
    assert (dgps.output_every, dgps.latency_periods) == (6, 3)  # 10 Hz and ~50 ms at full scale, at the rig


@pytest.mark.parametrize("overrides, key", [
    (['target.sensor="laser"'], "target.sensor"),
    (['target.sensor="rel-dgps"', "rig.target_sensor.rel_dgps.latency_s=0.003"],
     "rig.target_sensor.rel_dgps.latency_s"),
    (['target.sensor="laser-tracker"', "rig.target_sensor.laser_tracker.output_period_s=0.0125"],
     "rig.target_sensor.laser_tracker.output_period_s"),
    (['target.sensor="rel-dgps"', "rig.target_sensor.rel_dgps.velocity_noise_mps=-0.1"],
     "target_sensor.rel_dgps.velocity_noise_mps"),
    (['target.sensor="rel-dgps"', 'target.lead="vel"'], "target.lead"),
])
def test_bad_sensor_config_is_refused_naming_the_key(overrides, key):
    with pytest.raises(ConfigError) as caught:
        build(load_scenario("ship-to-ship", ["duration_s=1.0", *overrides]))
    said = str(caught.value)
    assert key in said and "\n" not in said, said


def test_the_cli_refuses_an_off_grid_latency_in_one_line():
    code, said, err = run_hil("sim", "ship-to-ship", "--no-record", "--set", 'target.sensor="rel-dgps"',
                              "--set", "rig.target_sensor.rel_dgps.latency_s=0.003")
    assert code == 2 and len(err.strip().splitlines()) == 1, said + err
    assert "rig.target_sensor.rel_dgps.latency_s" in err and "whole number of control periods" in err, err


def _series(overrides: list[str]):
    from hil.sim import compiled

    _, series = compiled.run(build(load_scenario("ship-to-ship", ["duration_s=1.5", *overrides])))
    return series


SERIES = ("tool_global_m", "x_ref_local_m", "u", "q", "target_m")


def test_a_sensor_with_nothing_to_add_is_the_truth_bit_for_bit():
    """Zero noise and bias, every period, no latency: the sensor's path changes not one bit of the session; with
    the preset's timing alone it does (so the comparison can fail)."""
    truth = _series(['target.sensor="truth"'])
    zero = ["rig.target_sensor.rel_dgps." + k for k in ("position_noise_horizontal_m=0.0",
                                                          "position_noise_vertical_m=0.0", "position_bias_sigma_m=0.0",
                                                          "velocity_noise_mps=0.0", "output_period_s=0.005",
                                                          "latency_s=0.0")]
    identity = _series(['target.sensor="rel-dgps"', 'target.lead="acceleration"', *zero])  # nothing to lead either
    for name in SERIES:
        assert np.array_equal(getattr(truth, name), getattr(identity, name)), name
    late = _series(['target.sensor="rel-dgps"', *zero[:4]])  # the preset's hold and latency, no noise
    assert np.array_equal(truth.target_m, late.target_m)  # the truth the metrics use is the same ...
    assert not np.array_equal(truth.x_ref_local_m, late.x_ref_local_m)  # ... what the controller follows is not


@pytest.mark.parametrize("lead", ["off", "velocity", "acceleration"])
def test_the_compiled_loop_plays_a_sensor_preset_as_the_python_loop_bit_for_bit(lead):
    from hil.review.series import SeriesCollector
    from hil.sim import compiled, loop

    setup = build(load_scenario("ship-to-ship", ["duration_s=1.5", 'target.sensor="rel-dgps"', f'target.lead="{lead}"']))
    assert not compiled.unsupported(setup)
    collector = SeriesCollector(300, setup.plant.rig.geometry.base_offset_m)
    loop.run(setup, collector)
    python = collector.series()
    _, fast = compiled.run(setup)
    truth = _series([])
    for name in SERIES:
        assert np.array_equal(getattr(python, name), getattr(fast, name)), name
    assert not np.array_equal(truth.x_ref_local_m, fast.x_ref_local_m)  # the noise reached the reference
    if lead != "off":  # and the lead changed what is followed
        assert not np.array_equal(_series(['target.sensor="rel-dgps"', 'target.lead="off"']).x_ref_local_m,
                                  fast.x_ref_local_m)


@pytest.mark.slow
def test_lockstep_with_a_sensor_preset_is_hil_sim_bit_for_bit_and_replays_exactly(tmp_path):
    """With the default lead ("velocity"): the controller service leads the same outputs by the same ages."""
    preset = ["--set", "duration_s=1.0", "--set", 'target.sensor="rel-dgps"']
    code, said, err = run_hil("sim", "ship-to-ship", "--out", str(tmp_path / "sim.mcap"), "--quiet", *preset)
    assert code == 0, said + err
    code, said, err = run_hil("run", "ship-to-ship", "--mode", "lockstep", "--out", str(tmp_path / "ls.mcap"), *preset)
    assert code == 0 and "200/200 ticks" in said, said + err
    for stream in DATA_FIELDS:
        a, b = fields(tmp_path / "ls.mcap", stream), fields(tmp_path / "sim.mcap", stream)
        for name in DATA_FIELDS[stream]:
            assert same(a[name][:200], b[name][:200]), f"{stream}.{name}"
    # the controller replayed on the recorded target/state, through the same seeded sensor: the commands exactly
    code, said, err = run_hil("replay", str(tmp_path / "ls.mcap"), "--controller", "--quiet")
    assert code == 0 and "max |du| = 0.000e+00" in said, said + err


# The lead (target.lead, crane_controller.target_follow.lead_sample): the sensor's output brought over its age.

def _moving(t_s: float, v=(0.03, -0.05), a=(0.0, 0.0)):
    """A point at constant acceleration a from velocity v at t = 0 (a = 0: constant velocity), as a TargetSample."""
    from crane_controller.target_follow import TargetSample

    return TargetSample(t_s, (0.01 + v[0] * t_s + 0.5 * a[0] * t_s**2, -0.02 + v[1] * t_s + 0.5 * a[1] * t_s**2),
                        (v[0] + a[0] * t_s, v[1] + a[1] * t_s), a)


def _sensed(lead: str, every: int, latency: int, n: int = 120, **motion):
    """What the controller follows at each period of a noiseless sensor of `_moving`, led with `lead`, and the truth."""
    from hil.sim.target import TargetSensing

    sensing = TargetSensing(_params(every=every, latency=latency), seed=0, noise=False, lead=lead, control_dt_s=DT)
    return [(sensing.measure(_moving(k * DT, **motion)), _moving(k * DT, **motion), sensing.model.age_periods)
            for k in range(n)]


@pytest.mark.parametrize("every, latency", [(1, 0), (3, 2), (6, 3)])
def test_led_at_constant_velocity_a_point_at_constant_velocity_is_the_true_one(every, latency):
    """No noise: the led point is the true one now (to rounding) however old the output; unled it lags by v age."""
    led_off = zip(_sensed("velocity", every, latency), _sensed("off", every, latency))
    for k, ((led, true, age), (off, _, _)) in enumerate(led_off):
        if led is None:
            assert k < latency
            continue
        assert age == latency + (k - latency) % every  # the latency, and the periods the output has been held
        assert led.position_m == pytest.approx(true.position_m, abs=1e-15)
        assert led.velocity_mps == true.velocity_mps and led.accel_mps2 == true.accel_mps2
        lag = (true.position_m[0] - off.position_m[0], true.position_m[1] - off.position_m[1])
        assert lag == pytest.approx((0.03 * age * DT, -0.05 * age * DT), abs=1e-15)


def test_at_constant_acceleration_the_velocity_lead_is_off_by_half_a_age_squared_and_the_acceleration_lead_not():
    a = (0.4, -0.9)
    for (vel, true, age), (acc, _, _) in zip(_sensed("velocity", 6, 3, a=a), _sensed("acceleration", 6, 3, a=a)):
        if vel is None:
            continue
        age_s = age * DT
        for axis in (0, 1):
            error = true.position_m[axis] - vel.position_m[axis]
            assert abs(error) <= 0.5 * abs(a[axis]) * age_s**2 + 1e-15
            assert error == pytest.approx(0.5 * a[axis] * age_s**2, abs=1e-15)  # the bound is what it costs
        assert acc.position_m == pytest.approx(true.position_m, abs=1e-15)
        assert acc.velocity_mps == pytest.approx(true.velocity_mps, abs=1e-15)


def test_the_lead_off_passes_the_sensors_output_through_unchanged():
    from crane_controller.target_follow import lead_sample

    out = [m for m, _, _ in _sensed("off", 6, 3)]
    assert all(lead_sample(m, 0.03, "off") is m for m in out if m is not None)
    raw = RelativeSensorModel(_params(every=6, latency=3))
    for k, m in enumerate(out):
        s = raw.sample(tuple(x for part in _moving(k * DT)[1:] for x in part))
        assert (m is None and s is None) or (*m.position_m, *m.velocity_mps, *m.accel_mps2) == s
