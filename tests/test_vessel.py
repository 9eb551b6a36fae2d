"""Vessel motion: the RAO table (five DOF, head to bow seas), its closed-form source, Froude scaling,
the ship-motion profile, its spec and the envelope check of a sea too big for the vessel."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import platform_motion as pm
from hil.config import ConfigError
from hil.messages import codec
from hil.messages.heave_hil_pb2 import PlatformState
from hil.scenario.profile_files import PROFILE_DIR, load_profile_file, load_profile_spec
from platform_motion.hull_rao import OSV_80M, OSV_80M_COMMENTS, G_MPS2, box_hull_raos, osv_80m_table
from platform_motion.profile_spec import build_profile, check_motion
from platform_motion.profiles import pose_sample_of
from platform_motion.sea_state import WaveComponents
from platform_motion.vessel import (
    DATA_DIR,
    VESSEL_DOFS,
    RaoTableError,
    VesselMotion,
    at_point,
    format_rao_csv,
    load_rao_csv,
    parse_rao_csv,
    vessel_motion,
)

FAST = settings(max_examples=30, deadline=None)
TABLE = load_rao_csv(DATA_DIR / "osv-80m.csv")
HEAD, BOW = (build_profile(load_profile_file(f"vessel-1to10-hs2.5-tp8-{name}")[0]) for name in ("head", "bow"))
DOF = {name: j for j, name in enumerate(VESSEL_DOFS)}


def one_wave(amplitude_m: float, frequency_hz: float, phase_rad: float) -> WaveComponents:
    return WaveComponents(np.array([amplitude_m]), np.array([frequency_hz]), np.array([phase_rad]))


def row(heading_deg: float, frequency_hz: float) -> dict[str, float]:
    """One row of the shipped CSV as written (deg/m, deg)."""
    lines = [line for line in (DATA_DIR / "osv-80m.csv").read_text().splitlines() if not line.startswith("#")]
    header = lines[0].split(",")
    for line in lines[1:]:
        values = dict(zip(header, map(float, line.split(","))))
        if values["heading_deg"] == heading_deg and abs(values["frequency_hz"] - frequency_hz) < 1e-9:
            return values
    raise AssertionError(f"no row {heading_deg}, {frequency_hz}")


# -- the table and where it comes from ----------------------------------------------------------------
def test_the_shipped_table_is_what_its_stated_method_gives_and_says_so():
    fresh = osv_80m_table()
    assert TABLE.headings_deg == (180.0, 165.0, 150.0, 135.0) and TABLE.band_hz == (0.02, 0.6)
    written = TABLE.amplitude * np.exp(1j * TABLE.phase_rad)
    computed = fresh.amplitude * np.exp(1j * fresh.phase_rad)
    assert np.allclose(written, computed, rtol=1e-6, atol=1e-9)  # 7 significant digits in the file
    assert TABLE.comments[: len(OSV_80M_COMMENTS)] == tuple(c.strip() for c in OSV_80M_COMMENTS)
    assert any("Jensen, A. E. Mansour, A. S. Olsen" in c for c in TABLE.comments)


def test_closed_form_limits_long_waves_follow_the_surface_short_waves_do_nothing():
    f = np.array([0.005, 2.0])
    k = (2.0 * math.pi * f[0]) ** 2 / G_MPS2
    for heading in (180.0, 150.0, 135.0):
        raos = box_hull_raos(OSV_80M, f, heading)
        cos_b, sin_b = math.cos(math.radians(heading)), math.sin(math.radians(heading))
        assert raos["heave"][0] == pytest.approx(1.0, abs=1e-3)
        # long waves: the deck is the water surface, the ship moves with the particles' orbit
        assert raos["surge"][0] == pytest.approx(-1j * cos_b, abs=2e-3)
        assert raos["sway"][0] == pytest.approx(-1j * sin_b, abs=2e-3)
        assert raos["pitch"][0] == pytest.approx(1j * k * cos_b, rel=2e-3)  # minus the slope along x
        assert all(abs(raos[dof][1]) < 1e-3 for dof in VESSEL_DOFS)
    head = box_hull_raos(OSV_80M, np.linspace(0.02, 0.6, 50), 180.0)
    assert np.all(head["sway"] == 0.0) and np.all(head["roll"] == 0.0)
    assert OSV_80M.heave_period_s == pytest.approx(2.0 * math.pi * math.sqrt(12.0 / G_MPS2))


def test_heave_and_pitch_closed_forms_are_the_strip_integrals_of_the_box():
    # The same box by strips: exciting force per metre rho g B kappa (1 - k T + i D) exp(i q x), section
    # mass = added mass = rho B T, restoring rho g B, damping D; heave and pitch solved as a coupled pair.
    hull, f = OSV_80M, np.array([0.06, 0.1, 0.13, 0.17, 0.25])
    x = np.linspace(-hull.length_m / 2.0, hull.length_m / 2.0, 4001)
    b, d = hull.box_breadth_m, hull.draught_m
    for heading in (180.0, 150.0, 135.0):
        closed = box_hull_raos(hull, f, heading)
        for i, fi in enumerate(f):
            w = 2.0 * math.pi * fi
            k = w * w / G_MPS2
            q = -k * math.cos(math.radians(heading))
            damping = (2.0 * math.sin(k * b / 2.0) * math.exp(-k * d)) ** 2 / (k * b)
            force = b * math.exp(-k * d) * (1.0 - k * d + 1j * damping) * np.exp(1j * q * x)  # / (rho g)
            impedance = b * (1.0 - 2.0 * k * d + 1j * damping)  # -(m' + a') w^2 + i w b' + c', / (rho g)
            # deck at x moves z - x theta (positive pitch lowers the bow); moments are about y (-x F_z)
            matrix = np.array([[np.trapezoid(impedance + 0 * x, x), np.trapezoid(-x * impedance, x)],
                               [np.trapezoid(-x * impedance, x), np.trapezoid(x * x * impedance, x)]])
            z, theta = np.linalg.solve(matrix, [np.trapezoid(force, x), np.trapezoid(-x * force, x)])
            assert closed["heave"][i] == pytest.approx(z, rel=1e-5, abs=1e-7), (heading, fi)
            assert closed["pitch"][i] == pytest.approx(theta, rel=1e-5, abs=1e-9), (heading, fi)


def test_each_dof_carries_the_variance_of_its_response_spectrum():
    from platform_motion.sea_state import SeaState

    sea, heading, n = SeaState(2.5, 8.0, "pm"), 150.0, 10.0
    spec = load_profile_file("vessel-1to10-hs2.5-tp8-bow")[0]
    f = np.linspace(spec.band_ratio[0] / sea.tp_s, spec.band_ratio[1] / sea.tp_s, 20001)
    amplitude, _ = TABLE.response(heading, f)
    # The components carry exactly Hs^2 / 16 inside the band: the spectrum there, renormalised.
    psd = sea.psd(f) * (sea.hs_m**2 / 16.0) / np.trapezoid(sea.psd(f), f)
    for j, dof in enumerate(VESSEL_DOFS):
        expected = np.trapezoid(amplitude[j] ** 2 * psd, f)  # m^2 or rad^2, full scale
        length = 1.0 if dof in ("roll", "pitch") else 1.0 / n
        variance = 0.5 * float(np.sum(np.asarray(BOW.amplitudes[j]) ** 2)) / length**2
        assert variance == pytest.approx(expected, rel=0.01), dof  # 0.1-0.3 % from the jittered components


def test_a_single_frequency_sea_moves_each_dof_by_the_table_row_with_its_phase():
    a, f, phi, scale = 1.2, 0.1, 0.3, 10.0  # full scale; 0.1 Hz is a row of the table
    motion = vessel_motion(one_wave(a, f, phi), TABLE, 150.0, scale=scale, ramp_s=2.0, duration_s=60.0)
    r = row(150.0, f)
    w = 2.0 * math.pi * f * math.sqrt(scale)
    for t in (10.0, 17.3, 31.9):
        s = motion.pose_sample(t)
        got = dict(zip(("surge", "sway", "heave", "roll", "pitch"), s.pose.as_tuple()[:5]))
        for dof in VESSEL_DOFS:
            rotational = dof in ("roll", "pitch")
            amplitude = math.radians(r[f"{dof}_deg_per_m"]) * a if rotational else r[f"{dof}_m_per_m"] * a / scale
            expected = amplitude * math.sin(w * t + phi + math.radians(r[f"{dof}_phase_deg"]))
            assert got[dof] == pytest.approx(expected, abs=1e-9), dof
    # Pitch leads heave by the table's phase difference: the zero crossings are that far apart.
    lead = math.radians(r["pitch_phase_deg"] - r["heave_phase_deg"])
    t_heave = (2.0 * math.pi * 3 - phi - math.radians(r["heave_phase_deg"])) / w  # a heave up-crossing
    t_pitch = t_heave - lead / w
    assert motion.pose_sample(t_pitch).pose.pitch_rad == pytest.approx(0.0, abs=1e-9)
    assert motion.pose_sample(t_pitch).velocity.pitch_radps > 0.0


def test_froude_scaling_round_trips_and_scales_rad_per_metre_with_n():
    n = 10.0
    model = TABLE.froude_scaled(n)
    back = model.froude_scaled(1.0 / n)
    assert np.allclose(back.frequency_hz, TABLE.frequency_hz) and np.allclose(back.amplitude, TABLE.amplitude)
    pitch = DOF["pitch"]
    assert model.amplitude[0, pitch, 20] == pytest.approx(n * TABLE.amplitude[0, pitch, 20])  # deg/m -> deg/(m/N)
    assert model.amplitude[0, DOF["heave"], 20] == TABLE.amplitude[0, DOF["heave"], 20]
    assert model.frequency_hz[20] == pytest.approx(TABLE.frequency_hz[20] * math.sqrt(n))
    # The full-scale sea through the full-scale table, then scaled == the scaled sea through the scaled table.
    rng = np.random.default_rng(5)
    waves = WaveComponents(rng.uniform(0.1, 1.0, 12), np.sort(rng.uniform(0.05, 0.3, 12)), rng.uniform(0, 6.28, 12))
    scaled_waves = WaveComponents(waves.amplitudes_m / n, waves.frequencies_hz * math.sqrt(n), waves.phases_rad)
    a = vessel_motion(waves, TABLE, 135.0, scale=n, ramp_s=1.0, duration_s=30.0)
    b = vessel_motion(scaled_waves, model, 135.0, scale=1.0, ramp_s=1.0, duration_s=30.0)
    t = np.linspace(0.5, 29.5, 200)
    for x, y in zip(a.sample_array(t), b.sample_array(t)):
        assert np.allclose(x, y, rtol=1e-9, atol=1e-12)


def test_head_seas_give_exactly_zero_roll_and_sway_bow_seas_do_not():
    t = np.linspace(0.0, 300.0, 3001)
    head, bow = HEAD.sample_array(t)[0], BOW.sample_array(t)[0]
    assert np.all(head[:, DOF["sway"]] == 0.0) and np.all(head[:, DOF["roll"]] == 0.0)
    rms = lambda x: float(np.sqrt(np.mean(x**2)))  # noqa: E731
    assert rms(bow[:, DOF["roll"]]) > math.radians(0.3) and rms(bow[:, DOF["sway"]]) > 0.003
    assert rms(head[:, DOF["pitch"]]) > math.radians(0.5) and rms(head[:, DOF["surge"]]) > 0.01
    assert pose_sample_of(HEAD, 100.0).pose.yaw_rad == 0.0


def test_a_deck_point_moves_with_the_ship_as_a_rigid_body():
    x, y, z = -25.0, 4.0, 8.0  # full scale: the crane 25 m aft, 4 m to port, 8 m above the waterline
    waves = one_wave(1.0, 0.12, 0.7)
    at_ref = vessel_motion(waves, TABLE, 150.0, scale=10.0, ramp_s=1.0, duration_s=30.0)
    at_crane = vessel_motion(waves, TABLE, 150.0, scale=10.0, ramp_s=1.0, duration_s=30.0, point_m=(x, y, z))
    for t in (3.0, 11.1, 20.4):
        r, c = at_ref.pose_sample(t).pose, at_crane.pose_sample(t).pose
        assert c.z_m == pytest.approx(r.z_m + (y * r.roll_rad - x * r.pitch_rad) / 10.0, abs=1e-12)
        assert c.x_m == pytest.approx(r.x_m + z * r.pitch_rad / 10.0, abs=1e-12)
        assert c.y_m == pytest.approx(r.y_m - z * r.roll_rad / 10.0, abs=1e-12)
        assert (c.roll_rad, c.pitch_rad) == pytest.approx((r.roll_rad, r.pitch_rad), abs=1e-15)
    with pytest.raises(pm.ProfileError, match="point_m"):
        at_point(TABLE.amplitude[0], TABLE.phase_rad[0], (math.nan, 0.0, 0.0))


# -- the profile -----------------------------------------------------------------------------------------
@FAST
@given(t=st.floats(0.001, 299.999), others=st.lists(st.floats(0.0, 300.0), max_size=5))
def test_vessel_motion_is_pure_in_t_and_its_heave_is_its_pose_heave(t, others):
    first = BOW.pose_sample(t)
    for u in others:
        BOW.pose_sample(u)
    assert BOW.pose_sample(t) == first
    assert BOW.sample(t) == first.heave


@FAST
@given(t=st.floats(0.01, 299.99))
def test_vessel_motion_rates_and_accelerations_are_the_derivatives_of_its_pose(t):
    h = 1e-5
    def at(x: float) -> np.ndarray:
        sample = pose_sample_of(BOW, x)
        return np.array(sample.pose.as_tuple() + sample.velocity.as_tuple())

    before, after = at(t - h), at(t + h)
    here = pose_sample_of(BOW, t)
    rate, accel = np.array(here.velocity.as_tuple()), np.array(here.acceleration.as_tuple())
    assert np.allclose((after[:6] - before[:6]) / (2 * h), rate, atol=1e-6)
    assert np.allclose((after[6:] - before[6:]) / (2 * h), accel, atol=1e-5)


def test_vessel_motion_starts_and_ends_at_rest_and_the_array_matches_the_scalar():
    for t in (0.0, -1.0, 300.0, 301.0):
        s = BOW.pose_sample(t)
        assert s.pose == pm.Pose() and s.velocity == pm.PoseVelocity() and s.acceleration == pm.PoseAcceleration()
    t = np.linspace(0.0, 300.0, 257)
    x, v, a = BOW.sample_array(t)
    scalar = [BOW.pose_sample(u) for u in t]
    assert np.allclose(x, [s.pose.as_tuple()[:5] for s in scalar], atol=1e-15)
    assert np.allclose(a, [s.acceleration.as_tuple()[:5] for s in scalar], atol=1e-14)
    with pytest.raises(pm.ProfileError, match="shape"):
        VesselMotion((0.1,), ((0.1,),) * 4, ((0.0,),) * 4, ramp_s=1.0)


def test_platform_state_carries_surge_pitch_and_the_out_of_plane_dofs():
    st_ = pm.platform_state_at(BOW, pm.EM1500_GEOMETRY, 100.0)
    expected = BOW.pose_sample(100.0)
    assert st_.pose == expected.pose and abs(st_.pose.x_m) > 1e-4 and abs(st_.pose.pitch_rad) > 1e-4
    assert st_.leg_lengths_m == pm.leg_lengths(pm.EM1500_GEOMETRY, expected.pose)
    msg = PlatformState.FromString(codec.platform_state(b"", st_, "pm:vessel-1to10-hs2.5-tp8-bow", False))
    assert tuple(msg.position) == (expected.pose.x_m, expected.pose.y_m, expected.pose.z_m)
    assert tuple(msg.orientation_rpy) == (expected.pose.roll_rad, expected.pose.pitch_rad, 0.0)
    assert tuple(msg.velocity) == expected.velocity.as_tuple()
    assert tuple(msg.acceleration) == expected.acceleration.as_tuple()


def test_a_recorded_session_of_the_bow_profile_has_every_dof_it_gives(tmp_path):
    from hil.recording.reader import open_recording
    from hil.scenario.schema import load_scenario
    from hil.sim.session import simulate

    overrides = ["duration_s=3.0", 'platform.spec={kind="pm", hs_m=2.5, tp_s=8.0, scale=10.0, seed=4, ramp_s=1.0, '
                 'vessel={raos="osv-80m", heading_deg=150.0}}']
    loaded = load_scenario("paper-c-irregular", overrides)
    out = simulate(loaded, tmp_path / "bow.mcap").path
    s = open_recording(out).stream("hil/local/platform/state")
    profile = build_profile(loaded.scenario.platform.spec)
    t = np.asarray(s["header.t"])
    expected = np.array([profile.pose_sample(float(u)).pose.as_tuple() for u in t])
    assert np.allclose(np.asarray(s["position"]), expected[:, :3], rtol=0.0, atol=1e-12)  # header.t is rounded to ns
    assert np.allclose(np.asarray(s["orientation_rpy"]), expected[:, 3:], rtol=0.0, atol=1e-12)
    assert np.max(np.abs(expected[:, [0, 1, 3, 4]]), axis=0).min() > 1e-4  # surge, sway, roll and pitch all move


def test_the_generator_builds_an_injected_vessel_profile_as_hil_inject_does_and_refuses_a_bad_one(tmp_path):
    from argparse import Namespace

    from hil.cli.inject import OperatorFailed, request_of
    from services._inject import InjectRefused, parse_request

    args = Namespace(stop=False, profile="vessel-1to10-hs2.5-tp8-bow", fade_s=None, at=20.0, note="")
    profile, name, fade_s, spec = parse_request(request_of(args))
    assert isinstance(profile, VesselMotion) and name == "pm:vessel-1to10-hs2.5-tp8-bow" and fade_s == 5.0
    assert profile.pose_sample(42.0) == BOW.pose_sample(42.0) and '"heading_deg": 150.0' in spec
    bad = tmp_path / "bad.toml"
    bad.write_text('kind = "pm"\nhs_m = 2.5\ntp_s = 8.0\nvessel = { raos = "osv-80m", heading_deg = 120.0 }\n')
    with pytest.raises(OperatorFailed, match="no heading 120 deg in the table"):  # refused before anything is sent
        request_of(Namespace(stop=False, profile=str(bad), fade_s=None, at=None, note=""))
    request = request_of(args)
    request.spec_toml = bad.read_text()
    with pytest.raises(InjectRefused, match="no heading 120 deg in the table; it has 180, 165, 150, 135 deg"):
        parse_request(request)


# -- the file format and the spec -------------------------------------------------------------------------
def test_the_csv_round_trips():
    text = format_rao_csv(TABLE, TABLE.comments)
    again = parse_rao_csv(text, "again.csv")
    assert again.headings_deg == TABLE.headings_deg and again.frequency_hz == TABLE.frequency_hz
    assert np.allclose(again.amplitude * np.exp(1j * again.phase_rad), TABLE.amplitude * np.exp(1j * TABLE.phase_rad),
                       rtol=1e-6, atol=1e-12)
    assert format_rao_csv(again, again.comments) == text  # a fixed point after one pass


HEADER = ",".join(TABLE_COLUMNS := ("heading_deg", "frequency_hz", "surge_m_per_m", "surge_phase_deg", "sway_m_per_m",
                                    "sway_phase_deg", "heave_m_per_m", "heave_phase_deg", "roll_deg_per_m",
                                    "roll_phase_deg", "pitch_deg_per_m", "pitch_phase_deg"))
@FAST
@given(data=st.data(), headings=st.sets(st.sampled_from([180.0, 165.0, 150.0, 135.0, 90.0]), min_size=1, max_size=3),
       count=st.integers(2, 6))
def test_any_table_round_trips_through_its_csv(data, headings, count):
    from platform_motion.vessel import VesselRaos

    frequencies = tuple(sorted(data.draw(st.sets(st.integers(1, 400), min_size=count, max_size=count))))
    frequencies = tuple(f / 400.0 for f in frequencies)
    shape = (len(headings), len(VESSEL_DOFS), count)
    numbers = st.floats(0.0, 5.0, allow_subnormal=False)
    size = math.prod(shape)
    amplitude = np.array(data.draw(st.lists(numbers, min_size=size, max_size=size))).reshape(shape)
    phase = np.array(data.draw(st.lists(st.floats(-3.14, 3.14), min_size=amplitude.size,
                                        max_size=amplitude.size))).reshape(shape)
    table = VesselRaos(tuple(sorted(headings)), frequencies, amplitude, phase, "drawn")
    again = parse_rao_csv(format_rao_csv(table, ("drawn by hypothesis",)), "drawn.csv")
    assert again.headings_deg == table.headings_deg and again.frequency_hz == pytest.approx(frequencies, rel=1e-6)
    assert np.allclose(again.amplitude, amplitude, rtol=1e-6, atol=1e-12)
    shown = amplitude > 0.0  # a zero amplitude is written with phase 0
    assert np.allclose(np.exp(1j * again.phase_rad[shown]), np.exp(1j * phase[shown]), atol=1e-6)
    assert again.comments == ("drawn by hypothesis",)


def test_a_vessel_spec_round_trips_through_the_json_of_its_events():
    import json

    from hil.config import load_typed, to_plain
    from platform_motion.profile_spec import ProfileSpec

    spec, _ = load_profile_file("vessel-1to10-hs2.5-tp8-bow")
    # every key, as the inject events hold it
    again = load_typed(ProfileSpec, json.loads(json.dumps(to_plain(spec))), "event.json")
    assert again == spec and build_profile(again).pose_sample(50.0) == BOW.pose_sample(50.0)


REST = "0.5,90,0,0,0.8,-5,0,0,1.2,-95"  # the ten amplitude and phase columns
GOOD = f"180,0.1,{REST}"


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", "empty table"),
        ("heading_deg,frequency_hz,heave_m_per_m\n", "line 1: header missing surge_m_per_m"),
        (f"{HEADER}\n{GOOD}\n180,0.2,0.5,90,0,0,x,-5,0,0,1.2,-95\n", "line 3: column 'heave_m_per_m' is 'x'"),
        (f"{HEADER}\n{GOOD}\n180,0.2,0.5,90,0,0,nan,-5,0,0,1.2,-95\n", "not a finite number"),
        (f"{HEADER}\n{GOOD}\n180,0.2,-0.5,90,0,0,1,-5,0,0,1.2,-95\n", "an amplitude is >= 0"),
        (f"{HEADER}\n{GOOD}\n180,0.05,0.5,90,0,0,1,-5,0,0,1.2,-95\n", "line 3: frequency_hz must increase"),
        (f"{HEADER}\n{GOOD}\n180,0.2,0.5,90\n", "line 3: 4 values, expected 12"),
        (f"{HEADER}\n{GOOD}\n180,0.2,{REST}\n150,0.1,{REST}\n150,0.3,{REST}\n",
         "line 4: heading 150 deg is not on the frequencies of heading 180 deg"),
    ],
)
def test_malformed_rao_tables_name_the_line_and_column(text, match):
    with pytest.raises(RaoTableError, match=match):
        parse_rao_csv(text, "bad.csv")


SEA = {"kind": "pm", "hs_m": 2.5, "tp_s": 8.0, "scale": 10.0, "duration_s": 60.0}


@pytest.mark.parametrize(
    ("data", "key", "match"),
    [
        ({**SEA, "vessel": {"raos": "osv-80m", "headng_deg": 150.0}}, "vessel.headng_deg",
         "did you mean 'heading_deg'"),
        ({**SEA, "vessel": {"heading_deg": 150.0}}, "vessel.raos", "missing required key"),
        ({**SEA, "vessel": {"raos": "osv-80m", "heading_deg": 400.0}}, "vessel.heading_deg", "must be <= 360"),
        ({**SEA, "vessel": {"raos": "osv-80m", "point_m": [1.0, 2.0]}}, "vessel.point_m", "expected an array of 3"),
        ({**SEA, "vessel": {"raos": "osv-80m"}, "rao": {"kind": "second_order"}}, None, "vessel and rao exclude"),
        ({**SEA, "vessel": {"raos": "osv-80m"}, "tilt": {"frequency_hz": 0.1}}, None, "vessel and tilt exclude"),
        ({"kind": "sine", "frequency_hz": 0.2, "vessel": {"raos": "osv-80m"}}, "vessel",
         "does not apply to kind 'sine'"),
    ],
)
def test_malformed_vessel_specs_name_the_key(data, key, match):
    with pytest.raises(ConfigError, match=match) as info:
        load_profile_spec(data, "bad.toml")
    if key is not None:
        assert info.value.key == key


def test_vessel_specs_that_cannot_be_built_say_why_in_one_line(tmp_path):
    cases = [
        ({**SEA, "vessel": {"raos": "osv-80m", "heading_deg": 90.0}},
         "no heading 90 deg in the table; it has 180, 165, 150, 135"),
        ({**SEA, "vessel": {"raos": "trawler"}}, "no shipped RAO table of that name \\(shipped: osv-80m"),
        ({**SEA, "vessel": {"raos": "mine.csv"}}, "mine.csv: cannot read the RAO table"),
        ({**SEA, "tp_s": 3.0, "vessel": {"raos": "osv-80m"}}, "the table covers 0.02-0.6 Hz; the sea reaches"),
    ]
    for data, match in cases:
        spec = load_profile_spec(data, "t.toml")
        with pytest.raises(pm.ProfileError, match=match) as info:
            build_profile(spec, base_dir=tmp_path)
        assert "\n" not in str(info.value)
    # A table of your own, next to the spec, in the same format.
    (tmp_path / "mine.csv").write_text(format_rao_csv(TABLE))
    spec = load_profile_spec({**SEA, "vessel": {"raos": "mine.csv", "heading_deg": 135.0}}, "t.toml")
    mine = build_profile(spec, base_dir=tmp_path)
    shipped = build_profile(load_profile_spec({**SEA, "vessel": {"raos": "osv-80m", "heading_deg": 135.0}}, "t.toml"))
    assert mine.pose_sample(20.0).pose == pytest.approx(shipped.pose_sample(20.0).pose, abs=1e-9)


# -- the envelope ---------------------------------------------------------------------------------------
def test_the_shipped_vessel_profiles_fit_the_em1500_for_their_whole_duration():
    for profile in (HEAD, BOW):
        assert check_motion(pm.EM1500_ENVELOPE, pm.EM1500_GEOMETRY, profile, 20.0) is None


def test_a_sea_too_big_for_the_vessel_on_the_platform_is_refused_naming_the_dof_and_limit(capsys, tmp_path):
    from hil.cli.main import main

    # Hs 6 m, Tp 10 s from the starboard bow: the 10 s roll resonance rolls the deck past the EM1500's 5 deg.
    big = tmp_path / "big.toml"
    big.write_text('kind = "pm"\nhs_m = 6.0\ntp_s = 10.0\nscale = 10.0\nseed = 4\nduration_s = 20.0\n'
                   'vessel = { raos = "osv-80m", heading_deg = 135.0 }\n')
    spec, _ = load_profile_file(str(big))
    violation = check_motion(pm.EM1500_ENVELOPE, pm.EM1500_GEOMETRY, build_profile(spec), 50.0)
    assert (violation.dof, violation.quantity) == ("roll", "position")
    assert abs(violation.value) > pm.EM1500_ENVELOPE.roll.position == violation.limit
    assert main(["profile", "preview", str(big), "--rate-hz", "50"]) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert "the roll position" in err and "exceeds its limit of ±0.0872665 rad" in err and len(err.splitlines()) == 1
    assert "RMS (steady part)" in captured.out and "roll.position" in captured.out
