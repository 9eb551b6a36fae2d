"""The compiled metrics-only loop (hil.sim.compiled) gives hil.sim.loop.run's numbers bit for bit, or stands aside."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import platform_motion as pm
from hil.plant.sensors import NoiseStream
from hil.review.series import SeriesCollector
from hil.scenario.build import build
from hil.scenario.schema import load_scenario
from hil.sim import compiled as sim_compiled
from hil.sim import loop as sim
from hil.sim.session import simulate


def python_series(setup):
    collector = SeriesCollector(int(round(setup.scenario.duration_s / setup.control_dt_s)) + 1,
                                setup.plant.rig.geometry.base_offset_m, setup.mru)
    sim.run(setup, collector)
    return collector.series()


def assert_same_series(a, b):
    for f in dataclasses.fields(a):
        x, y = np.asarray(getattr(a, f.name)), np.asarray(getattr(b, f.name))
        assert x.shape == y.shape and np.array_equal(x, y), f"{f.name} differs by {np.max(np.abs(x - y))}"
    assert (a.deck_measured is None) == (b.deck_measured is None)


@pytest.mark.parametrize("name, overrides", [
    ("paper-a", ["duration_s=3"]),  # the payload dropped from 45 deg
    ("paper-b", ["duration_s=4", "task.move_start_s=0.5", "task.move_duration_s=2.5"]),  # a swing-free move
    ("paper-b-off", ["duration_s=3", "task.move_start_s=0.5", "task.move_duration_s=2"]),  # minimum jerk, damping off
    ("paper-c", ["duration_s=3", "controller.swing_damping='paper'", "controller.kd=0.3"]),
    ("paper-c-irregular", ["duration_s=3"]),  # a spec profile (multisine sea)
    ("paper-c", ["duration_s=3", "plant.sensor_noise=false"]),
    ("paper-c-pitch-surge", ["duration_s=3"]),  # the deck's whole in-plane motion, measured from the legs
    ("paper-c-pitch-mru-high-grade", ["duration_s=3"]),  # ... from an MRU, read every period
    ("paper-c-pitch-mru-mid-grade", ["duration_s=3", "platform.spec.tilt.surge_amplitude_m=0.05"]),  # every 2nd, late
    ("paper-c-pitch-mru-mid-grade", ["duration_s=2", "plant.sensor_noise=false"]),  # the filter and delay alone
])
def test_compiled_loop_gives_the_python_loops_series_bit_for_bit(name, overrides):
    setup = build(load_scenario(name, overrides))
    played = sim_compiled.run(setup)
    assert played is not None, sim_compiled.unsupported(setup)
    result, series = played
    assert result.periods == len(series.t_s) == int(round(setup.scenario.duration_s / setup.control_dt_s))
    assert_same_series(python_series(setup), series)


def test_compiled_loop_plays_a_pitching_deck_and_a_setpoint_event_bit_for_bit():
    setpoint = "events=[{kind='setpoint', at_s=1.0, target_m=[1.1, 0.95], move_duration_s=1.0}]"
    setup = build(load_scenario("paper-c", ["duration_s=2.5", setpoint]))
    setup = dataclasses.replace(setup, profile=pm.TiltedSine(setup.profile, 0.3, roll_amplitude_rad=0.02,
                                                               pitch_amplitude_rad=0.03, ramp_s=0.5))
    played = sim_compiled.run(setup)
    assert played is not None
    assert_same_series(python_series(setup), played[1])


@pytest.mark.parametrize("name, overrides, why", [
    ("paper-c-sea-change", [], "sensor faults"),
    ("paper-c", ["duration_s=0.5", "transport.delay_s=0.002"], "a transport delay"),
])
def test_what_the_compiled_loop_cannot_play_falls_back_to_the_python_loop(name, overrides, why):
    loaded = load_scenario(name, overrides)
    assert why in sim_compiled.unsupported(build(loaded))
    assert sim_compiled.run(build(loaded)) is None
    if name == "paper-c":  # simulate() runs the Python loop instead (the four timed parts are its)
        outcome = simulate(loaded, None)
        assert outcome.result.timings.plant_s > 0.0 and outcome.result.timings.compiled_loop_s == 0.0


def test_metrics_only_simulate_uses_the_compiled_loop_and_gives_the_python_loops_metrics():
    loaded = load_scenario("paper-c", ["duration_s=3"])
    compiled = simulate(loaded, None)
    assert compiled.result.timings.compiled_loop_s > 0.0
    assert compiled.metrics == simulate(loaded, None, compiled=False).metrics


def test_platform_states_are_platform_state_at_at_every_instant():
    setup = build(load_scenario("paper-c-sea-change"))  # a schedule: the 1:10 sea injected, a stop
    tilted = pm.TiltedSine(pm.SineHeave(0.1, 0.2, ramp_in_s=1.0), 0.3, roll_amplitude_rad=0.02,
                           pitch_amplitude_rad=0.03, surge_amplitude_m=0.05, ramp_s=1.0)
    times = [k * 0.005 + 0.005 for k in range(0, 8000, 7)]
    for profile in (setup.profile, tilted, pm.SineHeave(0.15, 0.2, ramp_in_s=5.0)):
        states = pm.platform_states(profile, setup.platform_geometry, times)
        for i, t in enumerate(times):
            s = pm.platform_state_at(profile, setup.platform_geometry, t)
            assert (states.heave_m[i], states.heave_rate_mps[i], states.heave_accel_mps2[i]) == \
                (s.heave_m, s.heave_rate_mps, s.heave_accel_mps2)
            assert (states.roll_rad[i], states.pitch_rad[i], states.pitch_rate_radps[i], states.pitch_accel_radps2[i]) \
                == (s.pose.roll_rad, s.pose.pitch_rad, s.velocity.pitch_radps, s.acceleration.pitch_radps2)
            assert (states.surge_m[i], states.surge_rate_mps[i], states.surge_accel_mps2[i], states.sway_m[i],
                    states.yaw_rad[i]) == (s.pose.x_m, s.velocity.x_mps, s.acceleration.x_mps2, s.pose.y_m, s.pose.yaw_rad)
            assert tuple(states.leg_lengths_m[i].tolist()) == s.leg_lengths_m
            assert states.state(i) == s


def test_noise_blocks_continue_the_one_at_a_time_sequence():
    one, many = NoiseStream(3, "pressure", block=64), NoiseStream(3, "pressure", block=64)
    expected = [one.normal() for _ in range(500)]
    got = [many.normal()] + many.normals(10) + many.block(300).tolist() + many.normals(189)
    assert got == expected
    assert all(math.isfinite(v) for v in got)


def test_the_compiled_loops_cache_key_follows_the_sources_it_compiles_in():
    digest = sim_compiled.sources_digest()
    assert len(digest) == 64 and digest == sim_compiled.sources_digest()
    assert digest in [c.cell_contents for c in sim_compiled._periods.py_func.__closure__]


def test_a_recording_through_the_compiled_loop_is_the_python_loops_byte_for_byte(tmp_path):
    from hil.recording.reader import open_recording
    from hil.recording.session_file import McapSink

    setup = build(load_scenario("paper-b", ["duration_s=2.0", "task.move_start_s=0.2", "task.move_duration_s=1.5"]))
    paths = []
    for compiled in (True, False):
        path = tmp_path / f"{compiled}.mcap"
        sink = McapSink(path, "local", {"what": "test"}, "lqr4", (0.7, 0.5, 0.5), epoch_ns=1_000_000_000, offload=False)
        sink.boot = "fixed"
        result = sim_compiled.run(setup, sink) if compiled else sim.run(setup, sink)
        sink.close()
        assert result is not None
        paths.append(path)
    a, b = (open_recording(p) for p in paths)
    assert a.topics == b.topics and len(a.topics) >= 7
    for topic in a.topics:
        ma, mb = a.stream(topic).messages, b.stream(topic).messages
        assert len(ma) == len(mb)
        assert [m.SerializeToString() for m in ma] == [m.SerializeToString() for m in mb], topic
    assert len(a.stream("hil/local/plant/state").messages) == 400


def test_the_compiled_controller_raises_the_python_controllers_errors():
    from numba import njit

    from crane_controller import redundancy
    from hil.sim import compiled_controller  # noqa: F401  (registers the controller's functions with numba)

    solve = njit(lambda jac: redundancy.weighted_solve(jac, (1.0, 1.0, 1.0), 0.1, 0.1))
    singular = (1.0, 0.0, 0.0, 1.0, 0.0, 0.0)  # both rows alike
    with pytest.raises(redundancy.SingularPoseError, match=r"Jacobian is singular \(det J W\^-1 J\^T = .*\): the crane"):
        redundancy.weighted_solve(singular, (1.0, 1.0, 1.0), 0.1, 0.1)
    with pytest.raises(redundancy.SingularPoseError, match=r"Jacobian is singular"):
        solve(singular)
    assert solve((1.0, 0.5, 0.2, -0.3, 1.0, 0.4)) == redundancy.weighted_solve((1.0, 0.5, 0.2, -0.3, 1.0, 0.4),
                                                                              (1.0, 1.0, 1.0), 0.1, 0.1)
