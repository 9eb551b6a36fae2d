"""Shipped scenarios load and smoke-run; broken scenario files get errors that name what is wrong."""
from __future__ import annotations

import math

import pytest

import crane_controller as cc
from hil.config import ConfigError
from hil.review.series import SeriesCollector
from hil.scenario.build import build
from hil.scenario.schema import load_scenario, shipped_scenarios
from hil.sim.loop import run


def test_the_six_paper_scenarios_are_shipped():
    assert {"paper-a", "paper-b", "paper-c", "paper-a-off", "paper-b-off", "paper-c-off"} <= set(shipped_scenarios())


@pytest.mark.parametrize("name", shipped_scenarios())
def test_every_shipped_scenario_smoke_runs(name):
    setup = build(load_scenario(name, ["duration_s=0.25", "events=[]"]))  # its events: the test below
    collector = SeriesCollector(100, setup.plant.rig.geometry.base_offset_m)
    result = run(setup, collector)
    assert result.periods == 50
    series = collector.series()
    assert all(math.isfinite(v) for v in series.q.ravel())


@pytest.mark.parametrize("name", [n for n in shipped_scenarios() if load_scenario(n).scenario.events])
def test_every_shipped_scenario_with_events_builds_and_plays_them_or_says_why_not(name):
    loaded = load_scenario(name)
    setup = build(loaded)  # every inject checked against the envelope, every setpoint against the workspace
    needs_processes = [ev for ev in loaded.scenario.events if ev.kind in ("stream_fault", "kill")]
    if needs_processes:
        with pytest.raises(ConfigError, match=r"need the services as processes.*hil run"):
            run(setup, SeriesCollector(10, setup.plant.rig.geometry.base_offset_m))
    else:
        short = build(load_scenario(name, [f"duration_s={max(ev.at_s for ev in loaded.scenario.events) + 0.05}"]))
        collector = SeriesCollector(int(short.scenario.duration_s * 200) + 2, short.plant.rig.geometry.base_offset_m)
        run(short, collector)
        assert all(math.isfinite(v) for v in collector.series().q.ravel())


def test_off_variants_only_turn_swing_damping_off():
    for base in ("paper-a", "paper-b", "paper-c"):
        on, off = load_scenario(base).scenario, load_scenario(f"{base}-off").scenario
        assert off.controller.swing_damping == "off" and on.controller.swing_damping == "lqr4"
        assert off.task == on.task and off.platform == on.platform and off.plant == on.plant


def test_paper_c_is_the_papers_heave():
    sc = load_scenario("paper-c").scenario
    assert (sc.platform.profile, sc.platform.amplitude_m, sc.platform.frequency_hz) == ("sine", 0.15, 0.2)
    assert sc.plant.valve_flow_scale == pytest.approx(1.1) and sc.plant.payload_mass_scale == pytest.approx(1.1)


BROKEN = [
    ('name = "x"\n[task]\nkind = "circle"\n', r"task\.kind: expected one of 'hold', 'line'"),
    ('name = "x"\n[controller]\nkp_per_sec = 3.0\n', r"controller\.kp_per_sec: unknown key.*did you mean 'kp_per_s'"),
    ('name = "x"\nduration_s = "long"\n', r"duration_s: expected a number"),
    ('name = "x"\n[task]\npoint_m = [1.0]\n', r"task\.point_m"),
    ('name = "x"\n[plant]\nsensor_noise = 1\n', r"plant\.sensor_noise: expected"),
    ('name = "x"\n[task\n', r"line 2"),
    ('duration_s = 3.0\n', r"name: missing required key"),
    ('name = "x"\n[plant]\nvalve_flow_scale = -1.0\n', r"plant\.valve_flow_scale: must be >= 0\.1"),
    ('name = "x"\n[controller]\nestimator_accel_bias_per_s = -0.5\n', r"controller\.estimator_accel_bias_per_s: must be >= 0"),
    ('name = "x"\n[controller]\nestimator_accel_bias_per_s = "fast"\n', r"controller\.estimator_accel_bias_per_s: expected a number"),
    ('name = "x"\n[controller]\nestimator_gyro_bias_still_per_s = 500.0\n', r"estimator_gyro_bias_still_per_s: must be <= 100"),
    ('name = "x"\n[controller]\nestimator_align_s = -1.0\n', r"controller\.estimator_align_s: must be >= 0"),
]


@pytest.mark.parametrize("text,message", BROKEN)
def test_broken_scenario_files_name_file_key_and_expectation(tmp_path, text, message):
    path = tmp_path / "broken.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message) as info:
        load_scenario(str(path))
    assert "broken.toml" in str(info.value)


def test_unreachable_target_is_refused_before_running(tmp_path):
    path = tmp_path / "far.toml"
    path.write_text('name = "far"\n[task]\npoint_m = [5.0, 0.0]\n')
    with pytest.raises(ConfigError, match=r"task\.point_m: \[5\.0, 0\.0\] m is out of the crane's reach"):
        build(load_scenario(str(path)))


def test_profile_beyond_the_envelope_is_refused_with_time_and_dof(tmp_path):
    from platform_motion import EnvelopeError

    path = tmp_path / "big.toml"
    path.write_text('name = "big"\nduration_s = 20.0\n[platform]\nprofile = "sine"\namplitude_m = 0.5\nfrequency_hz = 0.2\n')
    with pytest.raises(EnvelopeError, match=r"heave"):
        build(load_scenario(str(path)))


def test_overrides_name_the_set_flag():
    with pytest.raises(ConfigError, match=r"--set controller\.nope=1"):
        load_scenario("paper-c", ["controller.nope=1"])


def test_unknown_scenario_lists_the_shipped_ones():
    with pytest.raises(ConfigError, match=r"not a shipped scenario.*paper-c"):
        load_scenario("paper-z")


def test_the_estimators_still_learning_rates_reach_the_controller():
    setup = build(load_scenario("paper-b", ["controller.estimator_accel_bias_per_s=0.7",
                                            "controller.estimator_gyro_bias_still_per_s=1.5",
                                            "controller.estimator_align_s=0.25"]))
    assert setup.controller.estimator.accel_bias_per_s == 0.7
    assert setup.controller.estimator.gyro_bias_still_per_s == 1.5
    assert setup.controller.estimator.align_s == 0.25
    default = build(load_scenario("paper-b")).controller
    assert default.estimator == cc.ControllerParams(model=default.model).estimator  # scenario defaults = library's


def test_friction_compensation_is_a_typed_key_on_by_default_in_b_off_too():
    assert build(load_scenario("paper-b")).controller.friction_compensation is True
    assert cc.ControllerParams(model=build(load_scenario("paper-b")).controller.model).friction_compensation is True
    off = build(load_scenario("paper-b", ["controller.friction_compensation=false"])).controller
    assert off.friction_compensation is False
    # B's baseline differs from paper-b only in its swing damping
    assert build(load_scenario("paper-b-off")).controller.friction_compensation is True
    with pytest.raises(ConfigError):
        load_scenario("paper-b", ["controller.friction_compensation=3"])


def test_plant_and_controller_share_the_nominal_rig_and_differ_only_where_a_scenario_says():
    from hil.plant import dynamics as dyn

    still = ["duration_s=3", "platform.amplitude_m=0.0"]
    nominal = build(load_scenario("paper-c", still))
    assert nominal.plant.rig == nominal.rig  # one rig file, both sides
    longer = build(load_scenario("paper-c", [*still, "plant.rig.geometry.link2_length_m=0.63"]))
    assert longer.rig == nominal.rig  # the controller keeps its nominal model ...
    assert longer.plant.rig.geometry.link2_length_m == 0.63  # ... the true plant has a 30 mm longer second link
    assert longer.plant.rig.geometry.link1_length_m == nominal.rig.geometry.link1_length_m
    assert (longer.plant_packed[dyn.P["l2"]], nominal.plant_packed[dyn.P["l2"]]) == (0.63, 0.6)

    def held_error_m(setup) -> float:
        """How far the true tool point ends from the target the controller holds (it measures through its model)."""
        n = int(round(setup.scenario.duration_s / setup.control_dt_s))
        collector = SeriesCollector(n + 1, setup.plant.rig.geometry.base_offset_m)
        run(setup, collector)
        return math.dist(collector.series().tool_global_m[-1], setup.scenario.task.point_m)

    # The testbed shows a geometry error in the controller's model: held to ~1 mm on the nominal rig, and
    # off by a share of the 30 mm (the controller believes it is on target) on the longer one.
    assert held_error_m(nominal) < 0.002
    assert 0.01 < held_error_m(longer) < 0.04


def test_a_plant_rig_patch_may_not_touch_what_both_sides_share():
    with pytest.raises(ConfigError, match=r"plant\.rig\.sensors: the true plant may differ .* sensors and timing"):
        load_scenario("paper-c", ["plant.rig.sensors.gyro_noise_radps=0.1"])
