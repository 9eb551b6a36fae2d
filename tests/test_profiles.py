"""Profiles beyond the sine: multi-sine, recorded motion, cross-fades, specs, envelope refusal, preview CLI."""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import platform_motion as pm
from hil.config import ConfigError
from hil.scenario.build import build
from hil.scenario.profile_files import (
    PROFILE_DIR,
    load_mcap_record,
    load_profile_file,
    load_profile_spec,
)
from hil.scenario.schema import load_scenario
from platform_motion.crossfade import CrossFade, stop, switch_to
from platform_motion.profile_spec import (
    ProfileSpec,
    build_profile,
    check_motion,
    sample_motion,
)
from platform_motion.profiles import (
    MultiSineHeave,
    PoseSample,
    fade_window,
    fade_window_array,
    pose_sample_of,
)
from platform_motion.recorded import (
    MotionRecord,
    RecordedMotion,
    RecordedMotionError,
    load_motion_csv,
    parse_motion_csv,
)
from platform_motion.sea_state import SeaState, irregular_heave

ROOT = Path(__file__).resolve().parents[1]
FAST = settings(max_examples=40, deadline=None)
MULTI = MultiSineHeave((0.08, 0.05, 0.02), (0.3, 0.42, 0.7), (0.0, 1.0, 2.5), ramp_s=3.0, duration_s=40.0)
SEA = irregular_heave(SeaState(2.5, 8.0), seed=3, ramp_s=4.0, scale=10.0, component_count=64, duration_s=60.0)


def as_vector(sample) -> np.ndarray:
    """Pose, rate, acceleration of a HeaveSample or PoseSample as one 18-vector."""
    if not isinstance(sample, PoseSample):
        sample = PoseSample.from_heave(sample)
    return np.array(sample.pose.as_tuple() + sample.velocity.as_tuple() + sample.acceleration.as_tuple())


def assert_derivatives_match(profile, t: float, h: float = 1e-5, use_pose: bool = True) -> None:
    """Central differences of position and rate agree with the analytic rate and acceleration."""
    at = (lambda x: as_vector(pose_sample_of(profile, x))) if use_pose else (lambda x: as_vector(profile.sample(x)))
    before, here, after = at(t - h), at(t), at(t + h)
    scale = 1.0 + np.abs(here).max()
    assert np.allclose((after[:6] - before[:6]) / (2 * h), here[6:12], atol=1e-5 * scale)
    assert np.allclose((after[6:12] - before[6:12]) / (2 * h), here[12:], atol=1e-4 * scale)


def assert_continuous_at(profile, t: float, eps: float = 1e-7) -> None:
    a, b = as_vector(pose_sample_of(profile, t - eps)), as_vector(pose_sample_of(profile, t + eps))
    assert np.allclose(a, b, atol=1e-4), (t, a - b)


# -- multi-sine and windows ------------------------------------------------------------------------
@FAST
@given(st.floats(0.01, 39.99))
def test_multisine_derivatives_are_analytic(t):
    assert_derivatives_match(MULTI, t, use_pose=False)


def test_multisine_starts_and_ends_at_rest_and_array_matches_scalar():
    for t in (0.0, 40.0, 45.0):
        assert MULTI.sample(t) == pm.HeaveSample(0.0, 0.0, 0.0)
    for t in (3.0, 37.0):
        assert_continuous_at(MULTI, t)
    t = np.linspace(-1.0, 41.0, 301)
    z, zd, zdd = MULTI.sample_array(t)
    scalar = np.array([[s.heave_m, s.heave_rate_mps, s.heave_accel_mps2] for s in map(MULTI.sample, t)])
    assert np.allclose(np.column_stack([z, zd, zdd]), scalar, atol=1e-12)
    windows = np.column_stack(fade_window_array(t, ramp_s=3.0, start_s=1.0, end_s=30.0))
    assert np.allclose(windows, [fade_window(x, ramp_s=3.0, start_s=1.0, end_s=30.0) for x in t])


def test_multisine_refuses_bad_components():
    with pytest.raises(pm.ProfileError, match="equal lengths"):
        MultiSineHeave((0.1,), (0.2, 0.3), (0.0,), ramp_s=1.0)
    with pytest.raises(pm.ProfileError, match="frequency"):
        MultiSineHeave((0.1,), (0.0,), (0.0,), ramp_s=1.0)


# -- cross-fade ------------------------------------------------------------------------------------
@FAST
@given(switch_s=st.floats(0.5, 30.0), fade_s=st.floats(0.2, 8.0), offset=st.floats(0.001, 0.999))
def test_crossfade_is_continuous_and_analytic(switch_s, fade_s, offset):
    faded = switch_to(MULTI, SEA, at_s=switch_s, fade_s=fade_s)
    for edge in (switch_s, switch_s + fade_s):
        assert_continuous_at(faded, edge)
    assert_derivatives_match(faded, switch_s + offset * fade_s)
    after = switch_s + fade_s + 1.0
    assert np.allclose(as_vector(faded.sample(after)), as_vector(SEA.sample(after - switch_s)), atol=1e-12)
    assert faded.sample(switch_s * 0.5) == MULTI.sample(switch_s * 0.5)


@FAST
@given(at_s=st.floats(4.0, 35.0), fade_s=st.floats(0.5, 6.0))
def test_stop_ramps_to_neutral(at_s, fade_s):
    stopped = stop(MULTI, at_s=at_s, fade_s=fade_s)
    assert stopped.duration_s == pytest.approx(at_s + fade_s)
    assert_continuous_at(stopped, at_s)
    assert_continuous_at(stopped, at_s + fade_s)
    assert_derivatives_match(stopped, at_s + 0.5 * fade_s)
    assert stopped.sample(at_s + fade_s + 0.01) == pm.HeaveSample(0.0, 0.0, 0.0)


def test_crossfade_blends_roll_and_pitch_too():
    t = np.linspace(0.0, 30.0, 301)
    record = MotionRecord(tuple(t), tuple(0.1 * np.sin(t)), tuple(0.03 * np.sin(0.7 * t)), tuple(0.02 * np.cos(t)))
    recorded = RecordedMotion(record, ramp_s=3.0)
    faded = CrossFade(recorded, MULTI, switch_s=10.0, fade_s=4.0)
    assert_continuous_at(faded, 10.0)
    assert_continuous_at(faded, 14.0)
    assert_derivatives_match(faded, 12.0)
    assert pose_sample_of(faded, 16.0).pose.roll_rad == 0.0  # the multi-sine has no roll
    with pytest.raises(pm.ProfileError, match="fade_s"):
        CrossFade(MULTI, SEA, switch_s=1.0, fade_s=0.0)


# -- recorded motion and its CSV loader ----------------------------------------------------------
def write_csv(path: Path, header: str, rows) -> Path:
    path.write_text(header + "\n" + "\n".join(",".join(str(v) for v in row) for row in rows) + "\n")
    return path


def test_csv_round_trip_reproduces_the_motion(tmp_path):
    t = np.arange(0.0, 40.0, 0.05)
    z, roll = 0.1 * np.sin(0.8 * t), 0.03 * np.sin(0.5 * t)
    path = write_csv(tmp_path / "ship.csv", "# recorded ship motion\nt,z,roll_deg,extra",
                     zip(t, z, np.degrees(roll), np.zeros_like(t)))
    record = load_motion_csv(path)
    assert record.pitch_rad is None and record.has_attitude
    motion = RecordedMotion(record, ramp_s=4.0)
    assert motion.duration_s == pytest.approx(t[-1])
    for x in (10.0, 17.33, 25.0):
        s = motion.pose_sample(x)
        assert s.pose.z_m == pytest.approx(0.1 * math.sin(0.8 * x), abs=1e-5)
        assert s.velocity.z_mps == pytest.approx(0.08 * math.cos(0.8 * x), abs=1e-4)
        assert s.acceleration.z_mps2 == pytest.approx(-0.064 * math.sin(0.8 * x), abs=2e-3)
        assert s.pose.roll_rad == pytest.approx(0.03 * math.sin(0.5 * x), abs=1e-5)
        assert_derivatives_match(motion, x)
    assert motion.sample(0.0) == pm.HeaveSample(0.0, 0.0, 0.0) == motion.sample(t[-1])
    scaled = record.froude_scaled(4.0)
    assert scaled.t_s[-1] == pytest.approx(t[-1] / 2.0) and scaled.z_m[20] == pytest.approx(z[20] / 4.0)
    assert scaled.roll_rad == record.roll_rad


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("t,roll\n0,0\n1,0\n", r"line 1: missing column 'z'"),
        ("", "empty file"),
        ("t,z\n0,0\n1,0\n1,0.1\n2,0\n", r"line 4: time must increase strictly; t = 1.0 s follows t = 1.0 s"),
        ("t,z\n0,0\n1,nan\n2,0\n3,0\n", r"line 3: column 'z' is 'nan', not a finite number"),
        ("t,z\n0,0\n1,abc\n", r"line 3: column 'z' is 'abc', not a number"),
        ("t,z\n0,0\n1\n", r"line 3: no value in column 'z'"),
        ("t,z,roll,roll_deg\n0,0,0,0\n", "given twice"),
        ("t,z\n0,0\n1,0\n", "at least 4 samples"),
    ],
)
def test_malformed_csv_files_get_clear_errors(text, match):
    with pytest.raises(RecordedMotionError, match=match) as info:
        parse_motion_csv(text, "ship.csv")
    assert str(info.value).startswith("ship.csv")


def test_recorded_motion_refuses_durations_it_cannot_play():
    record = MotionRecord(tuple(np.arange(10.0)), tuple(np.zeros(10)))
    with pytest.raises(pm.ProfileError, match="longer than the record"):
        RecordedMotion(record, ramp_s=1.0, duration_s=20.0)
    with pytest.raises(pm.ProfileError, match="too short"):
        RecordedMotion(record, ramp_s=5.0)


def test_mcap_loader_reads_a_platform_state_stream(tmp_path):
    from hil.messages import PlatformState
    from hil.recording import McapRecorder

    path, topic = tmp_path / "ship.mcap", "hil/test/platform/state"
    with McapRecorder(path) as recorder:
        recorder.add_channel(topic, PlatformState)
        for k in range(200):
            t = 0.05 * k
            message = PlatformState(heave=0.1 * math.sin(t), orientation_rpy=[0.01 * t, 0.0, 0.0], position=[0, 0, 1])
            message.header.t = t
            recorder.write(topic, message.SerializeToString(), k, k, k)
    record = load_mcap_record(path, topic, "heave", True)
    assert len(record.t_s) == 200 and record.z_m[10] == pytest.approx(0.1 * math.sin(0.5))
    assert record.roll_rad[100] == pytest.approx(0.05)
    assert load_mcap_record(path, topic, "position[2]", False).z_m[0] == 1.0
    with pytest.raises(RecordedMotionError, match="no column 'heav'"):
        load_mcap_record(path, topic, "heav", False)
    with pytest.raises(RecordedMotionError, match="no topic"):
        load_mcap_record(path, "hil/test/nothing", "heave", False)


# -- specs -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("path", sorted(PROFILE_DIR.glob("*.toml")), ids=lambda p: p.stem)
def test_every_shipped_profile_loads_builds_and_fits_the_em1500(path):
    spec, base_dir = load_profile_file(str(path))
    profile = build_profile(spec, base_dir=base_dir)
    end_s = min(profile.duration_s, 60.0)
    assert check_motion(pm.EM1500_ENVELOPE, pm.EM1500_GEOMETRY, profile, rate_hz=50.0, end_s=end_s) is None


def test_a_csv_profile_file_finds_its_record_next_to_it(tmp_path):
    t = np.arange(0.0, 100.0, 0.1)
    write_csv(tmp_path / "ship.csv", "t_s,heave_m,pitch", zip(t, 0.8 * np.sin(0.4 * t), 0.02 * np.sin(0.3 * t)))
    (tmp_path / "ship.toml").write_text('kind = "csv"\nfile = "ship.csv"\nscale = 4.0\nramp_s = 3.0\n')
    spec, base_dir = load_profile_file(str(tmp_path / "ship.toml"))
    profile = build_profile(spec, base_dir=base_dir)
    assert isinstance(profile, RecordedMotion) and profile.duration_s == pytest.approx(t[-1] / 2.0)
    s = profile.pose_sample(20.0)  # record time 40 s, heave / 4, pitch unscaled
    assert s.pose.z_m == pytest.approx(0.2 * math.sin(16.0), abs=1e-4)
    assert s.pose.pitch_rad == pytest.approx(0.02 * math.sin(12.0), abs=1e-5)
    assert check_motion(pm.EM1500_ENVELOPE, pm.EM1500_GEOMETRY, profile, 20.0) is None


def test_froude_scaling_of_a_sine_spec():
    spec = load_profile_spec({"kind": "sine", "amplitude_m": 1.5, "frequency_hz": 0.1, "scale": 100.0}, "t.toml")
    profile = build_profile(spec)
    assert (profile.amplitude_m, profile.frequency_hz) == pytest.approx((0.015, 1.0))


def test_a_tilt_table_adds_roll_and_pitch_sines_froude_scaled():
    spec = load_profile_spec({"kind": "sine", "amplitude_m": 1.0, "frequency_hz": 0.1, "scale": 4.0, "ramp_s": 2.0,
                              "tilt": {"frequency_hz": 0.05, "pitch_amplitude_rad": 0.03, "roll_amplitude_rad": 0.01,
                                       "roll_phase_rad": 0.5}}, "t.toml")
    profile = build_profile(spec)
    assert isinstance(profile, pm.TiltedSine) and profile.frequency_hz == pytest.approx(0.1)  # 0.05 * sqrt(4)
    t = 7.0  # after the ramp: the bare sines
    s = pose_sample_of(profile, t)
    w = 2.0 * math.pi * 0.1
    assert s.pose.z_m == pytest.approx(0.25 * math.sin(2.0 * math.pi * 0.2 * t))  # the heave is unchanged
    assert s.pose.pitch_rad == pytest.approx(0.03 * math.sin(w * t))
    assert s.pose.roll_rad == pytest.approx(0.01 * math.sin(w * t + 0.5))
    assert s.velocity.pitch_radps == pytest.approx(0.03 * w * math.cos(w * t))
    assert pose_sample_of(profile, 0.0).pose.pitch_rad == 0.0  # faded in from rest
    steep = load_profile_spec({"kind": "sine", "amplitude_m": 0.05, "frequency_hz": 0.2,
                               "tilt": {"frequency_hz": 0.2, "roll_amplitude_rad": 0.5}}, "t.toml")
    violation = check_motion(pm.EM1500_ENVELOPE, pm.EM1500_GEOMETRY, build_profile(steep), 50.0, end_s=30.0)
    assert violation.dof == "roll"  # the envelope check sees the added rotation


@pytest.mark.parametrize(
    ("data", "key", "match"),
    [
        ({"kind": "sine", "frequency_hz": 0.2, "hs_m": 2.0}, "hs_m", "does not apply to kind 'sine'"),
        ({"kind": "swell"}, "kind", "expected one of 'sine', 'multisine'"),
        ({"kind": "csv", "file": "a.csv", "start_s": 1.0}, "start_s", "does not apply to kind 'csv'"),
        ({"kind": "jonswap", "hs_m": 2.0, "tp_s": 8.0, "tpp": 1}, "tpp", "unknown key"),
        ({"kind": "jonswap", "hs_m": 2.0}, None, "needs 'tp_s'"),
        ({"kind": "jonswap", "hs_m": "2", "tp_s": 8.0}, "hs_m", "expected a number"),
        ({"kind": "pm", "hs_m": 2.0, "tp_s": 8.0, "ramp_s": -1.0}, "ramp_s", "must be >= 0.001"),
        ({"kind": "multisine", "components": [{"amplitude_m": 0.1}]}, "components[0].frequency_hz", "missing"),
        ({"kind": "jonswap", "hs_m": 2.0, "tp_s": 8.0, "rao": {"kind": "table", "damping_ratio": 0.5}}, "rao",
         "second_order"),
        ({"kind": "sine", "frequency_hz": 0.2, "tilt": {"frequency_hz": 0.1, "pitch_amp": 0.1}}, "tilt.pitch_amp",
         "did you mean 'pitch_amplitude_rad'"),
        ({"kind": "sine", "frequency_hz": 0.2, "tilt": {"pitch_amplitude_rad": 0.1}}, "tilt.frequency_hz", "missing"),
        ({"kind": "csv", "file": "a.csv", "tilt": {"frequency_hz": 0.1}}, "tilt", "does not apply to kind 'csv'"),
        ({"kind": "sine", "frequency_hz": 0.2, "start_s": 2.0, "tilt": {"frequency_hz": 0.1}}, None, "tilt needs start_s = 0"),
    ],
)
def test_malformed_profile_specs_name_key_and_expectation(data, key, match):
    with pytest.raises(ConfigError, match=match) as info:
        load_profile_spec(data, "bad.toml")
    assert info.value.source == "bad.toml"
    if key is not None:
        assert info.value.key == key


def test_a_malformed_profile_file_names_the_file(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text('kind = "jonswap"\nhs_m = 2.5\ntp_s = \n')
    with pytest.raises(ConfigError, match="broken.toml: line 3"):
        load_profile_file(str(path))
    path.write_text('kind = "csv"\nfile = "missing.csv"\n')
    spec, base_dir = load_profile_file(str(path))
    with pytest.raises(RecordedMotionError, match="missing.csv: cannot read"):
        build_profile(spec, base_dir=base_dir)
    with pytest.raises(pm.ProfileError, match="MCAP loader"):
        build_profile(ProfileSpec(kind="mcap", file="x.mcap", topic="t"))


# -- envelope refusal --------------------------------------------------------------------------------
def test_refusal_names_the_first_violating_sample():
    profile = MultiSineHeave((0.2, 0.03), (0.45, 1.1), (0.0, 0.3), ramp_s=2.0, duration_s=20.0)
    rate_hz = 100.0
    violation = check_motion(pm.EM1500_ENVELOPE, pm.EM1500_GEOMETRY, profile, rate_hz, end_s=20.0)
    t = np.arange(2001) / rate_hz
    z, zd, zdd = profile.sample_array(t)
    limits = pm.EM1500_ENVELOPE.heave
    beyond = np.column_stack([np.abs(z) > limits.position, np.abs(zd) > limits.velocity, np.abs(zdd) > limits.acceleration])
    first = int(np.flatnonzero(beyond.any(axis=1))[0])
    assert list(beyond[first]) == [False, True, False]  # the velocity limit goes first in this profile
    assert (violation.sample_index, violation.quantity, violation.dof) == (first, "velocity", "heave")
    assert violation.t_s == pytest.approx(t[first])
    assert violation.excess == pytest.approx(abs(zd[first]) - limits.velocity)
    assert f"sample {first}" in pm.EnvelopeError(violation).args[0]


def test_refusal_of_roll_and_of_a_leg_beyond_its_stroke():
    t = np.linspace(0.0, 20.0, 401)
    rolling = RecordedMotion(MotionRecord(tuple(t), tuple(0 * t), tuple(0.12 * np.sin(0.5 * t))), ramp_s=2.0)
    violation = check_motion(pm.EM1500_ENVELOPE, pm.EM1500_GEOMETRY, rolling, 50.0)
    assert (violation.dof, violation.quantity) == ("roll", "position")
    # An envelope with room for 0.6 m of heave: the EM1500's 0.4 m stroke runs out first.
    wide = pm.Envelope("wide", *(pm.DofLimits(1.0, 10.0, 100.0) for _ in range(6)))
    deep = MultiSineHeave((0.4,), (0.2,), (0.0,), ramp_s=2.0, duration_s=10.0)
    violation = check_motion(wide, pm.EM1500_GEOMETRY, deep, 100.0)
    assert violation.quantity == "stroke" and violation.leg_index == 0
    legs = sample_motion(deep, pm.EM1500_GEOMETRY, np.arange(violation.sample_index + 1) / 100.0).leg_lengths_m
    assert np.all(legs[:-1] <= pm.EM1500_GEOMETRY.leg_max_m) and legs[-1, 0] > pm.EM1500_GEOMETRY.leg_max_m


def test_paper_c_irregular_is_the_1to10_sea_and_passes_the_em1500():
    loaded = load_scenario("paper-c-irregular")
    spec = loaded.scenario.platform.spec
    assert (spec.kind, spec.hs_m, spec.tp_s, spec.scale) == ("jonswap", 2.5, 8.0, 10.0)
    assert loaded.scenario.task.point_m == (1.2, 0.9)
    setup = build(loaded)  # checks the whole 60 s at 200 Hz before anything moves
    assert isinstance(setup.profile, MultiSineHeave)
    refused = load_scenario("paper-c-irregular", ["platform.spec.seed=2"])
    with pytest.raises(pm.EnvelopeError, match="heave velocity"):
        build(refused)


def test_scenario_spec_table_and_profile_must_agree():
    with pytest.raises(ConfigError, match="platform.spec"):
        build(load_scenario("paper-c", ["platform.profile=\"spec\""]))
    with pytest.raises(ConfigError, match="platform.spec"):
        build(load_scenario("paper-c-irregular", ["platform.profile=\"sine\""]))


# -- the preview command -----------------------------------------------------------------------------
def test_preview_cli_writes_csv_and_png(tmp_path):
    out, png = tmp_path / "sea.csv", tmp_path / "sea.png"
    result = subprocess.run(
        [sys.executable, "-m", "hil.cli.main", "profile", "preview", str(PROFILE_DIR / "sea-1to10-hs2.5-tp8.toml"),
         "--out", str(out), "--png", str(png), "--duration", "30", "--rate-hz", "50"],
        capture_output=True, text=True, cwd=ROOT, timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert "Hs (4 std z)" in result.stdout and "heave.velocity" in result.stdout and "envelope: OK" in result.stdout
    header = out.read_text().splitlines()[0].split(",")
    assert header[:4] == ["t_s", "z_m", "zd_mps", "zdd_mps2"] and "leg5_m" in header
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape == (1501, len(header))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_preview_cli_refuses_a_profile_beyond_the_envelope(tmp_path, capsys):
    from hil.cli.main import main

    path = tmp_path / "big.toml"
    path.write_text('kind = "sine"\namplitude_m = 0.35\nfrequency_hz = 0.1\nramp_s = 2.0\nduration_s = 20.0\n')
    assert main(["profile", "preview", str(path), "--rate-hz", "20", "--out", str(tmp_path / "big.csv")]) == 2
    captured = capsys.readouterr()
    assert "heave.position         -0.05 m" in captured.out  # the margin, negative: beyond the limit
    assert "heave position" in captured.err and "exceeds its limit of ±0.3 m" in captured.err
    assert (tmp_path / "big.csv").exists()  # written anyway, to look at what was refused
    (tmp_path / "bad.toml").write_text('kind = "sine"\nfrequency_hz = 0.1\nhs_m = 1.0\n')
    assert main(["profile", "preview", str(tmp_path / "bad.toml")]) == 2
    assert "bad.toml: hs_m: does not apply to kind 'sine'" in capsys.readouterr().err
