"""Heave profiles injected while a session runs, and a scenario's timed events and faults.

Pure parts (the motion schedule, the fault cores, the scenario schema) are checked directly;
`hil inject` and the faults that need processes run real `hil run` sessions (a router and four
services on loopback, lockstep), read back with the independent mcap reader. No sleeps: every
wait is on a line the runner prints or on a process exit.
"""
from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hil_process import ROOT, HilProcess, hil_in_process

import platform_motion as pm
from hil.config import ConfigError
from hil.plant.faults import SensorFaults, StreamFaults
from hil.recording.reader import open_recording
from hil.scenario.build import build
from hil.scenario.schema import EventSpec, load_scenario
from hil.sim.session import simulate
from platform_motion.profiles import pose_sample_of
from platform_motion.schedule import MotionSchedule, SwitchRefused, plan_switch

DT = 0.005
SINE = pm.SineHeave(0.15, 0.2, ramp_in_s=5.0)
PLATFORM_FIELDS = ("heave", "heave_rate", "heave_accel", "position", "orientation_rpy", "velocity", "acceleration",
                   "leg_length", "profile", "ramping", "header.t", "header.seq")


def plan(schedule, profile, at_s, *, earliest_s=0.0, fade_s=2.0, end_s=40.0):
    return plan_switch(schedule, profile, name="new", at_s=at_s, fade_s=fade_s, earliest_s=earliest_s, dt_s=DT,
                       end_s=end_s, envelope=pm.EM1500_ENVELOPE, geometry=pm.EM1500_GEOMETRY)


# -- the motion schedule (pure) ---------------------------------------------------------------

def test_a_switch_lands_on_the_first_tick_at_or_after_its_time_and_is_c2_continuous():
    sea = pm.SineHeave(0.1, 0.35, ramp_in_s=2.0)
    schedule = plan(plan(MotionSchedule(SINE, "sine"), sea, 10.0012), None, 20.0, fade_s=3.0)
    first, stop = schedule.switches
    assert first.at_s == pytest.approx(10.005) and stop.at_s == 20.0 and stop.profile is None
    motion = schedule.motion
    for at in (first.at_s, first.at_s + first.fade_s, stop.at_s, stop.at_s + stop.fade_s):
        before, after = pose_sample_of(motion, at - 1e-9), pose_sample_of(motion, at + 1e-9)
        assert after.pose.z_m == pytest.approx(before.pose.z_m, abs=1e-8)
        assert after.velocity.z_mps == pytest.approx(before.velocity.z_mps, abs=1e-6)
        assert after.acceleration.z_mps2 == pytest.approx(before.acceleration.z_mps2, abs=1e-5)
    # Analytic rate and acceleration are the derivatives of the blend, through the whole fade.
    t = np.arange(first.at_s - 0.5, first.at_s + first.fade_s + 0.5, 1e-3)
    z = np.array([motion.sample(x).heave_m for x in t])
    zd = np.array([motion.sample(x).heave_rate_mps for x in t])
    np.testing.assert_allclose(np.gradient(z, t)[2:-2], zd[2:-2], atol=2e-5)
    assert pose_sample_of(motion, 25.0).pose.z_m == 0.0  # at rest at neutral after the stop's fade
    assert schedule.label_at(5.0) == ("sine", False) and schedule.label_at(11.0) == ("new", True)


def test_a_switch_in_the_past_after_the_end_or_before_a_scheduled_one_is_refused():
    base = MotionSchedule(SINE, "sine")
    with pytest.raises(SwitchRefused, match=r"t = 1\.0000 s is already past: .* up to t = 2\.9950 s; the earliest "
                                            r"switch now is t = 3\.0000 s"):
        plan(base, None, 1.0, earliest_s=3.0)
    with pytest.raises(SwitchRefused, match=r"at or after the session's end"):
        plan(base, None, 40.0)
    with pytest.raises(SwitchRefused, match=r"already scheduled at t = 20\.0000 s"):
        plan(plan(base, None, 20.0), None, 10.0)


def test_an_injection_beyond_the_envelope_names_the_first_violating_tick_and_changes_nothing():
    base = MotionSchedule(SINE, "sine")
    big = pm.SineHeave(0.5, 0.1, ramp_in_s=3.0)
    with pytest.raises(pm.EnvelopeError) as info:
        plan(base, big, 10.0, fade_s=3.0)
    v = info.value.violation
    # Independently: the composed heave on the tick grid, and the first tick beyond any heave limit.
    lim = pm.EM1500_ENVELOPE.heave
    motion = pm.crossfade.CrossFade(SINE, big, switch_s=10.0, fade_s=3.0)
    ticks = np.arange(2000, 8001)
    s = [motion.sample(k * DT) for k in ticks]
    over = np.array([[abs(x.heave_m) > lim.position, abs(x.heave_rate_mps) > lim.velocity,
                      abs(x.heave_accel_mps2) > lim.acceleration] for x in s])
    first = int(np.argmax(over.any(axis=1)))
    assert v.sample_index == ticks[first] and v.t_s == pytest.approx(ticks[first] * DT)
    assert v.dof == "heave" and v.quantity == ("position", "velocity", "acceleration")[int(np.argmax(over[first]))]
    assert f"(sample {ticks[first]})" in str(info.value) and "exceeds its limit of" in str(info.value)
    assert base.switches == ()  # frozen: the refused plan left the schedule as it was


# -- scenario events: the schema ----------------------------------------------------------------

BROKEN_EVENTS = [
    ('{at_s=1.0, kind="teleport"}', r"events\[0\]\.kind: expected one of 'inject', 'stop'"),
    ('{kind="stop"}', r"events\[0\]\.at_s: missing required key"),
    ('{at_s=-1.0, kind="stop"}', r"events\[0\]\.at_s: must be >= 0"),
    ('{at_s=1.0, kind="stop", sensor="gyro"}', r"events\[0\]\.sensor: does not apply to kind 'stop'; it takes: at_s, fade_s"),
    ('{at_s=1.0, kind="inject"}', r"events\[0\]: invalid EventSpec: kind 'inject' needs exactly one of 'profile'"),
    ('{at_s=1.0, kind="inject", spec={kind="sine", amplitude_m=nan, frequency_hz=0.2}}',
     r"events\[0\]\.spec\.amplitude_m: must be a finite number"),
    ('{at_s=1.0, kind="setpoint"}', r"needs 'target_m'"),
    ('{at_s=1.0, kind="sensor_fault", sensor="gyro", mode="bias", value=0.1}', r"needs 'duration_s' > 0"),
    ('{at_s=1.0, kind="sensor_fault", sensor="sonar", mode="bias", value=0.1, duration_s=1.0}',
     r"'sensor' is 'sonar': expected one of 'joint1'"),
    ('{at_s=1.0, kind="sensor_fault", sensor="gyro", mode="stuck", value=0.1, duration_s=1.0}', r"takes no 'value'"),
    ('{at_s=1.0, kind="stream_fault", stream="platform/state", latency_s=0.01, duration_s=1.0}',
     r"'stream' is 'platform/state': expected one of 'plant/measurement', 'controller/command'"),
    ('{at_s=1.0, kind="stream_fault", stream="plant/measurement", duration_s=1.0}', r"needs 'latency_s' > 0"),
    ('{at_s=1.0, kind="stream_fault", stream="plant/measurement", latency_s=2.0, duration_s=1.0}',
     r"events\[0\]\.latency_s: must be <= 1\.0"),
    ('{at_s=1.0, kind="kill", service="plant"}', r"'service' is 'plant': expected one of 'controller', 'platform'"),
    ('{at_s=99.0, kind="stop"}', r"events\[0\]\.at_s: 99\.0 s is after the session's end"),
    ('{at_s=5.0, kind="stop"}, {at_s=5.0, kind="inject", profile="sine-0.15m-0.2hz"}',
     r"events\[1\]\.at_s: events\[0\] already switches"),
]


@pytest.mark.parametrize("events,message", BROKEN_EVENTS)
def test_malformed_events_name_the_event_the_key_and_what_was_expected(events, message):
    with pytest.raises(ConfigError, match=message):
        load_scenario("paper-c", [f"events=[{events}]"])


def test_events_that_cannot_happen_are_refused_at_build_naming_the_event():
    with pytest.raises(ConfigError, match=r"events\[0\]: inject at t = 10\.0 s refused: At t = .* the heave "
                                          r"position .* exceeds its limit of ±0\.3 m"):
        build(load_scenario("paper-c", ['events=[{at_s=10.0, kind="inject", spec={kind="sine", amplitude_m=0.5, '
                                        'frequency_hz=0.2}}]']))
    with pytest.raises(ConfigError, match=r"events\[0\]\.target_m: setpoint \[3\.000, 0\.800\] m is unreachable"):
        build(load_scenario("paper-c", ['events=[{at_s=10.0, kind="setpoint", target_m=[3.0, 0.8]}]']))


# -- sensor faults: their effect in the recording (hil sim) ---------------------------------------

def _measurements(tmp_path: Path, name: str, events: str) -> dict[str, np.ndarray]:
    outcome = simulate(load_scenario("paper-c", ["duration_s=2.0", f"events=[{events}]"]), tmp_path / f"{name}.mcap")
    rec = open_recording(outcome.path)
    s = rec.stream("hil/local/plant/measurement")
    out = {k: np.asarray(s[k]) for k in ("header.t", "pendulum_gyro_rate", "platform_leg_length",
                                         "telescope_position", "joint_angle", "encoder_counts")}
    out["true_q4_rate"] = np.asarray(rec.stream("hil/local/plant/state")["qd"])[:, 3]  # what the gyro should read
    return out


def test_sensor_faults_bias_noise_and_stuck_show_in_the_recorded_measurements(tmp_path):
    base = _measurements(tmp_path, "base", "")
    window = lambda m: (m["header.t"] >= 1.0) & (m["header.t"] < 1.5)  # noqa: E731
    bias = _measurements(tmp_path, "bias", '{at_s=1.0, kind="sensor_fault", sensor="gyro", mode="bias", value=0.05, '
                                           'duration_s=0.5}')
    w = window(base)
    before = base["header.t"] < 1.0
    np.testing.assert_array_equal(bias["pendulum_gyro_rate"][before], base["pendulum_gyro_rate"][before])
    # The loop reacts to the bias, so judge the reading against the rate the pendulum really had.
    error = bias["pendulum_gyro_rate"] - bias["true_q4_rate"]
    assert np.mean(error[w]) - np.mean(error[before]) == pytest.approx(0.05, abs=0.002)

    noise = _measurements(tmp_path, "noise", '{at_s=1.0, kind="sensor_fault", sensor="legs", mode="noise", '
                                             'value=0.003, duration_s=0.5}')
    extra = noise["platform_leg_length"][w] - base["platform_leg_length"][w]
    assert extra.shape[1] == 6 and np.std(extra) == pytest.approx(0.003, rel=0.15)
    np.testing.assert_array_equal(noise["platform_leg_length"][before], base["platform_leg_length"][before])

    stuck = _measurements(tmp_path, "stuck", '{at_s=1.0, kind="sensor_fault", sensor="joint1", mode="stuck", '
                                             'duration_s=0.5}')
    held = stuck["joint_angle"][w][:, 0]
    assert np.all(held == held[0]) and np.all(stuck["encoder_counts"][w][:, 0] == stuck["encoder_counts"][w][0, 0])
    after = stuck["header.t"] >= 1.5
    assert not np.all(stuck["joint_angle"][after][:, 0] == held[0])  # it moves again after the window

def test_sensor_fault_windows_give_one_begin_and_one_end_text_each():
    events = (EventSpec(at_s=1.0, kind="sensor_fault", sensor="gyro", mode="bias", value=0.05, duration_s=0.5),
              EventSpec(at_s=1.2, kind="sensor_fault", sensor="joint1", mode="stuck", duration_s=0.1))
    faults = SensorFaults(events, seed=3, encoder_counts_per_rev=4096.0)
    seen = [(k, text) for k in range(400) for text in faults.transitions(k * DT)]
    first = lambda t_s: next(k for k in range(400) if k * DT >= t_s)  # noqa: E731  (as the sensing sees it)
    assert [(k, re.search(r": (begins|ends) at", text).group(1)) for k, text in seen] == [
        (200, "begins"), (first(1.2), "begins"), (first(1.2 + 0.1), "ends"), (300, "ends")]
    assert seen[0][1] == "sensor gyro bias 0.05 rad/s over t = [1, 1.5) s: begins at t = 1.0000 s"


# -- stream faults: the pure core -----------------------------------------------------------------

def _stream_fault(lockstep: bool, **keys) -> StreamFaults:
    ev = EventSpec(at_s=1.0, kind="stream_fault", stream="plant/measurement", duration_s=0.5, **keys)
    return StreamFaults((ev,), "plant/measurement", DT, seed=3, lockstep=lockstep)


def test_latency_and_jitter_deliver_earlier_samples_in_order_and_reproducibly():
    runs = []
    for _ in range(2):
        f = _stream_fault(True, latency_s=0.010, jitter_s=0.010)
        runs.append([f.outgoing(k, k * DT).source for k in range(400)])
    src = np.array(runs[0])
    assert runs[0] == runs[1]
    k = np.arange(400)
    inside = (k * DT >= 1.0) & (k * DT < 1.5)
    assert np.all(src[~inside] == k[~inside])
    lag = k[inside] - src[inside]
    assert lag.min() >= 0 and lag.max() <= 4 and set(lag[5:]) >= {2, 3, 4}  # 10 ms + up to 10 ms: 2-4 ticks
    assert np.all(np.diff(src) >= 0)  # never older than what already went out


def test_a_dropout_sends_nothing_in_real_time_and_holds_the_last_sample_in_lockstep():
    rt, ls = _stream_fault(False, dropout=True), _stream_fault(True, dropout=True)
    rt_out = [rt.outgoing(k, k * DT) for k in range(400)]
    ls_out = [ls.outgoing(k, k * DT) for k in range(400)]
    assert [o.send for o in rt_out].count(False) == 100
    assert all(o.send for o in ls_out)
    assert {o.source for o in ls_out[200:300]} == {199} and ls_out[300].source == 300


# -- processes: `hil inject` during a lockstep run, and the link faults -----------------------------

def hil(*args: str, timeout_s: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hil.cli.main", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout_s)


def platform_fields(path: Path) -> dict[str, np.ndarray]:
    s = open_recording(path).stream("hil/local/platform/state")
    return {name: np.asarray(s[name]) for name in PLATFORM_FIELDS}


def events_of(path: Path) -> list[tuple[str, str, str]]:
    return [(e.source, e.kind, e.detail) for e in open_recording(path).stream("hil/local/events")]


BIG = 'kind = "sine"\namplitude_m = 0.4\nfrequency_hz = 0.2\nramp_s = 3.0\n'
SEA_AFTER_S = 5.5  # the session goes on this long after the switch (the sea 5 s past it, its fade done by then)
SESSION_S = 10.0  # room for a switch up to 4.5 s: wherever the plant was when it was stopped (measured: < 3 s)
TICKS = int(round(SESSION_S / DT))
PAUSE_TICK_TIMEOUT_S = 60.0  # the requests are made while the plant (which drives the ticks) is stopped
EARLIEST = re.compile(r"the earliest switch now is t = ([0-9.]+) s")


def _session_with_injections(tmp_path: Path, free_port, name: str) -> tuple[Path, list[str], float]:
    """A lockstep run whose plant is SIGSTOPped once it has ticked, while the requests are made: the ticks wait
    (a paused lockstep run plays bit for bit as an undisturbed one: the fault matrix's lockstep rows).

    Where the plant stopped depends on the host (at ~600 ticks/s, 0.5 s of wall time between health messages is
    1.5 s of session), so the switch is not at a fixed time: the refused stop at t = 0 names the earliest switch
    the generator can still make, and the injection goes 0.5-1 s after it, on a 0.5 s grid. Returns the
    recording, the replies, and the switch time."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    out = tmp_path / f"{name}.mcap"
    runner = HilProcess("run", "paper-c", "--mode", "lockstep", "--listen", endpoint, "--out", str(out), "--set",
                        f"duration_s={SESSION_S:g}", "--tick-timeout-s", str(PAUSE_TICK_TIMEOUT_S))
    plant = int(runner.wait_line(r"^started plant pid=(\d+)", 60).group(1))
    runner.wait_line(r"all services ready", 60)
    while float(runner.wait_line(r"progress t=([0-9.]+)", 60).group(1)) <= 0.0:
        pass  # the plant has ticked: the platform has sent its motion for t = 0, so a switch there is past
    os.kill(plant, signal.SIGSTOP)
    replies = []
    try:
        done = hil_in_process("inject", "--stop", "--at", "0", "--connect", endpoint)
        assert done.returncode == 1, done.stdout + done.stderr
        replies.append(done.stderr)
        earliest_s = float(EARLIEST.search(done.stderr).group(1))
        inject_at_s = math.floor(earliest_s / 0.5) * 0.5 + 1.0
        assert inject_at_s <= SESSION_S - SEA_AFTER_S, f"the plant was stopped only at t = {earliest_s} s"
        done = hil_in_process("inject", "sea-1to10-hs2.5-tp8", "--at", f"{inject_at_s:g}", "--connect", endpoint)
        assert done.returncode == 0, f"the injection was not accepted: {done.stderr}"
        replies.append(done.stdout)
        (tmp_path / "big.toml").write_text(BIG)
        done = hil_in_process("inject", str(tmp_path / "big.toml"), "--at", f"{inject_at_s + 2.5:g}",
                              "--connect", endpoint)
        assert done.returncode == 1, done.stdout + done.stderr
        replies.append(done.stderr)
    finally:
        os.kill(plant, signal.SIGCONT)
    code = runner.finish(60)
    stdout, stderr = "".join(runner.stdout), runner.stderr
    assert code == 0, stdout + stderr
    assert f"{TICKS}/{TICKS} ticks" in stdout
    return out, replies, inject_at_s


@pytest.mark.slow
def test_inject_at_T_in_lockstep_records_the_same_motion_every_time_and_refusals_move_nothing(tmp_path, free_port):
    a, (past, accepted, big), inject_at_s = _session_with_injections(tmp_path, free_port, "a")
    assert "stop refused: t = 0.0000 s is already past" in past
    assert f"accepted: jonswap:sea-1to10-hs2.5-tp8 from t = {inject_at_s:.4f} s" in accepted
    assert re.search(r"inject refused: At t = [0-9.]+ s \(sample \d+\) the heave (position|velocity|acceleration) "
                     r"[-0-9.e]+ m.* exceeds its limit of ±[0-9.]+ m.* by [0-9.e-]+", big), big
    fa = platform_fields(a)
    assert list(fa["header.seq"]) == list(range(TICKS + 1))
    # The same switch as a scenario event, in hil sim: bit for bit, so the refusals changed nothing and the
    # switch is at the tick it was asked for (however the requests were timed against the run).
    injected = f'events=[{{at_s={inject_at_s}, kind="inject", profile="sea-1to10-hs2.5-tp8"}}]'
    planned = simulate(load_scenario("paper-c", [f"duration_s={SESSION_S:g}", injected]), tmp_path / "planned.mcap").path
    fp = platform_fields(planned)
    assert len(fp["heave"]) == TICKS  # hil sim has no state after its last tick
    for name in PLATFORM_FIELDS:
        if name not in ("profile", "ramping", "header.seq"):  # hil sim names no profile phase (the run's are below)
            assert np.array_equal(fa[name][:TICKS], fp[name]), f"platform/state.{name} differs from hil sim's planned switch"
    # Against hil sim of the same scenario without the injection: equal up to T, the sea after it.
    fs = platform_fields(simulate(load_scenario("paper-c", [f"duration_s={SESSION_S:g}"]), tmp_path / "sim.mcap").path)
    k = int(round(inject_at_s / DT))
    np.testing.assert_array_equal(fa["heave"][: k + 1], fs["heave"][: k + 1])
    assert np.max(np.abs(fa["heave"][k + 400:TICKS] - fs["heave"][k + 400:TICKS])) > 0.05
    assert set(fa["profile"][:k]) == {"SineHeave"} and fa["profile"][k] == "jonswap:sea-1to10-hs2.5-tp8"
    assert fa["ramping"][k] and not fa["ramping"][k + 1000]
    # Both outcomes are events with the whole spec.
    kinds = [(kind, detail) for src, kind, detail in events_of(a) if src == "platform"]
    refused = [d for kind, d in kinds if kind == "inject_refused"]
    assert len(refused) == 2 and '"amplitude_m": 0.4' in refused[1] and big.strip().endswith(refused[1].split(" | ")[0])
    (ok,) = [d for kind, d in kinds if kind == "inject_accepted"]
    assert '"hs_m": 2.5' in ok and '"tp_s": 8.0' in ok and '"seed": 12' in ok
    assert any(kind == "profile_started" and f"t = {inject_at_s:.4f} s" in d for kind, d in kinds)


@pytest.mark.slow
def test_scenario_events_play_the_same_in_lockstep_as_in_hil_sim(tmp_path, free_port):
    events = ('events=[{at_s=1.0, kind="inject", spec={kind="sine", amplitude_m=0.05, frequency_hz=0.6, ramp_s=1.0}, '
              'fade_s=1.0}, {at_s=2.0, kind="setpoint", target_m=[1.3, 0.85], move_duration_s=1.0}, '
              '{at_s=2.5, kind="sensor_fault", sensor="gyro", mode="bias", value=0.02, duration_s=0.5}, '
              '{at_s=3.0, kind="sensor_fault", sensor="legs", mode="noise", value=0.002, duration_s=0.5}, '
              '{at_s=3.5, kind="sensor_fault", sensor="telescope", mode="stuck", duration_s=0.3}, '
              '{at_s=4.0, kind="stop", fade_s=0.8}]')
    overrides = ["--set", "duration_s=5", "--set", events]
    done = hil("run", "paper-c", "--listen", f"tcp/127.0.0.1:{free_port()}", "--out", str(tmp_path / "run.mcap"),
               *overrides, timeout_s=120)
    assert done.returncode == 0, done.stdout + done.stderr
    done = hil("sim", "paper-c", "--quiet", "--out", str(tmp_path / "sim.mcap"), *overrides)
    assert done.returncode == 0, done.stdout + done.stderr
    streams = {"plant/state": ("q", "qd", "tool_global", "u_applied", "heave"), "controller/status": ("x_ref", "q4_estimate"),
               "plant/measurement": ("pendulum_gyro_rate", "platform_leg_length", "telescope_position"),
               "platform/state": ("heave", "heave_rate", "heave_accel", "leg_length")}
    run, sim = open_recording(tmp_path / "run.mcap"), open_recording(tmp_path / "sim.mcap")
    for stream, names in streams.items():
        for name in names:
            a = np.asarray(run.stream(f"hil/local/{stream}")[name])[:1000]
            b = np.asarray(sim.stream(f"hil/local/{stream}")[name])[:1000]
            assert np.array_equal(a, b), f"{stream}.{name} differs between lockstep and hil sim"
    # Each sensor fault's window opens and closes as a "fault" event of the plant, the same in both.
    faults = [[e for e in events_of(tmp_path / name) if e[1] == "fault"] for name in ("run.mcap", "sim.mcap")]
    assert faults[0] == faults[1] and len(faults[0]) == 6, faults
    assert [d.split(": ")[-1].split()[0] for _s, _k, d in faults[1]] == ["begins", "ends"] * 3
    assert faults[1][0] == ("plant", "fault", "sensor gyro bias 0.02 rad/s over t = [2.5, 3) s: begins at t = 2.5000 s")
    x_ref = np.asarray(sim.stream("hil/local/controller/status")["x_ref"])
    assert not np.allclose(x_ref[400], x_ref[700])  # the setpoint moved the reference
    heave = np.asarray(sim.stream("hil/local/platform/state")["heave"])
    assert heave[980] == 0.0 and np.max(np.abs(heave[300:700])) > 0.04  # the sine played, then the stop


@pytest.mark.slow
def test_link_faults_scenario_delays_drops_and_kills_visibly_and_as_planned(tmp_path, free_port):
    out = tmp_path / "link.mcap"
    done = hil("run", "paper-c-link-faults", "--listen", f"tcp/127.0.0.1:{free_port()}", "--out", str(out),
               timeout_s=120)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "hil run: as planned: controller exited with -9" in done.stdout
    rec = open_recording(out)
    meas = rec.stream("hil/local/plant/measurement")
    seq, t = np.asarray(meas["header.seq"]), np.asarray(meas["header.t"])
    lag = np.round((seq * DT - t) / DT).astype(int)
    window = (seq * DT >= 3.0) & (seq * DT < 5.0)
    assert set(lag[~window]) == {0} and set(lag[window]) == {1, 2}  # 5 ms + up to 5 ms: 1 or 2 periods
    events = events_of(out)
    stale = [d for s, k, d in events if s == "plant" and k == "safe_entered"]
    assert stale and stale[0].startswith("stale_command: command t = 6.9950 s"), events
    assert any(s == "controller" and k == "fault" and "killed at t = 9.0000 s" in d for s, k, d in events)
    ticks = [(tick.phase, tick.detail) for tick in rec.stream("hil/local/lockstep/tick")]
    assert ticks[-1] == ("aborted", "liveliness_lost: controller gone at tick 1800 (t = 9.000 s)")
    states = rec.stream("hil/local/plant/state")
    arm, st = list(states["arm_state"]), np.asarray(states["header.t"])
    assert arm[int(round(6.9 / DT))] == "ARMED" and arm[int(round(7.1 / DT))] == "SAFE"
    assert st[-1] == pytest.approx(9.0)  # the run ended at the kill's tick


def test_platform_state_carries_the_roll_and_pitch_a_profile_gives_and_the_legs_follow_them():
    from platform_motion.recorded import MotionRecord, RecordedMotion

    t = np.linspace(0.0, 30.0, 301)
    record = MotionRecord(tuple(t), tuple(0.1 * np.sin(t)), tuple(0.03 * np.sin(0.7 * t)), tuple(0.02 * np.cos(t)))
    recorded = RecordedMotion(record, ramp_s=3.0)
    st = pm.platform_state_at(recorded, pm.EM1500_GEOMETRY, 12.0)
    expected = pose_sample_of(recorded, 12.0)
    assert st.pose == expected.pose and st.velocity == expected.velocity and st.acceleration == expected.acceleration
    assert abs(st.pose.roll_rad) > 1e-3 and abs(st.pose.pitch_rad) > 1e-3
    assert st.leg_lengths_m == pm.leg_lengths(pm.EM1500_GEOMETRY, st.pose) and len(set(st.leg_lengths_m)) > 1
    assert st.heave_m == st.pose.z_m
    # Pure heave is what it always was (the lockstep == hil sim numbers of paper-c rest on it).
    sine = pm.platform_state_at(SINE, pm.EM1500_GEOMETRY, 7.3)
    assert sine.pose == pm.Pose(z_m=SINE.sample(7.3).heave_m) and sine.heave_rate_mps == SINE.sample(7.3).heave_rate_mps
