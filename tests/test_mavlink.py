"""The MAVLink hardware backend: frames, the rig watchdog, the link layer, lockstep refusal."""
from __future__ import annotations

import math
import os
import subprocess
import sys
import time

import pytest
from hypothesis import given
from hypothesis import strategies as st

from hil.mavlink import dialect, frames, ids
from hil.mavlink import watchdog as wd
from hil.mavlink.link import Fault, LinkConfig, RigLink, Sample
from hil.mavlink.peer import ClockOffset
from hil.safety import state_machine as safety
from hil.safety.hardware import HardwareTimeModeError, check_time_mode
from tests.test_rig_emulator import emulator  # noqa: F401  (fixture)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
finite = st.floats(-100.0, 100.0, allow_nan=False)


@given(st.tuples(finite, finite, finite))
def test_ned_vector_round_trip(v):
    assert frames.ned_to_flu(frames.flu_to_ned(v)) == pytest.approx(v)
    assert frames.euler_ned_to_flu(frames.euler_flu_to_ned(v)) == pytest.approx(v)


@given(finite, finite, finite)
def test_pendulum_imu_round_trip(gyro, f_t, f_r):
    imu = frames.PendulumImu(gyro, (f_t, f_r))
    back = frames.imu_from_frd(frames.imu_to_frd(imu))
    assert back.gyro_radps == pytest.approx(gyro) and back.specific_force_mps2 == pytest.approx((f_t, f_r))


@pytest.mark.parametrize("ours, ned", [
    ((0.0, 0.0, 0.2), (0.0, 0.0, -0.2)),  # heave up = z down negative
    ((0.1, 0.0, 0.0), (0.1, 0.0, 0.0)),  # surge forward = north
    ((0.0, 0.1, 0.0), (0.0, -0.1, 0.0)),  # sway to port = west
])
def test_ned_analytic(ours, ned):
    assert tuple(frames.flu_to_ned(ours)) == pytest.approx(ned)


def test_imu_at_rest_reads_minus_g_on_z():
    frd = frames.imu_to_frd(frames.PendulumImu(0.0, (0.0, 9.81)))
    assert frd.zacc == pytest.approx(-9.81) and frd.xacc == 0.0 and frd.ygyro == 0.0
    assert frames.heave_from_ned(-0.25) == 0.25


def test_watchdog_deadman_table():
    cfg = wd.WatchdogConfig(0.050)
    s, _ = wd.step(cfg, wd.RigValves(), wd.WatchdogInputs(0.0, request=wd.Request.ARM))
    s, _ = wd.step(cfg, s, wd.WatchdogInputs(0.010, command=(0.3, 0.0, -0.1)))
    assert s.u_applied == (0.3, 0.0, -0.1) and s.load_holding_open
    s, ev = wd.step(cfg, s, wd.WatchdogInputs(0.060))
    assert s.state is wd.ValveState.ARMED and not ev  # 50 ms exactly is not over
    s, ev = wd.step(cfg, s, wd.WatchdogInputs(0.0601))
    assert s.state is wd.ValveState.SAFE and s.reason is wd.SafeReason.DEADMAN and s.u_applied == wd.ZERO_U
    assert not s.load_holding_open and [e.kind for e in ev] == ["safe_entered"]
    s, _ = wd.step(cfg, s, wd.WatchdogInputs(0.07, command=(0.5, 0.0, 0.0)))
    assert s.u_applied == wd.ZERO_U  # nothing leaves SAFE but an arm


@pytest.mark.parametrize("bad", [(math.nan, 0.0, 0.0), (1.5, 0.0, 0.0), (0.0,)])
def test_watchdog_bad_command_trips(bad):
    cfg = wd.WatchdogConfig()
    s, _ = wd.step(cfg, wd.RigValves(), wd.WatchdogInputs(0.0, request=wd.Request.ARM))
    s, _ = wd.step(cfg, s, wd.WatchdogInputs(0.001, command=bad))
    assert s.state is wd.ValveState.SAFE and s.reason is wd.SafeReason.BAD_COMMAND and s.refused == 1


def test_watchdog_config_error():
    with pytest.raises(ValueError, match="deadman_s"):
        wd.WatchdogConfig(0.0)


def test_lockstep_with_hardware_refused_pure():
    with pytest.raises(HardwareTimeModeError, match="runs on the wall clock"):
        check_time_mode("lockstep")
    check_time_mode("real-time")


def test_lockstep_with_mavlink_backend_refused_by_the_service():
    p = subprocess.run([sys.executable, "-m", "services.plant_adapter", "--backend", "mavlink", "--rig",
                        "udp:127.0.0.1:9", "--time-mode", "lockstep", "--scenario", "paper-c"],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 2, p.stderr
    assert "refused with --backend mavlink" in p.stderr and "real-time" in p.stderr
    assert "Traceback" not in p.stderr


def _poll_until(link, pred, timeout_s):
    end = time.monotonic() + timeout_s
    seen = []
    while time.monotonic() < end:
        for item in link.poll(0.005):
            seen.append(item)
            if pred(item):
                return item, seen
    raise AssertionError(f"nothing matched within {timeout_s} s; saw {len(seen)} items")


def test_link_samples_in_our_frames_and_timesync(emulator):  # noqa: F811
    port = emulator()
    link = RigLink(f"udp:127.0.0.1:{port}", LinkConfig(counts_per_rev=2**16))
    try:
        sample, _ = _poll_until(link, lambda i: isinstance(i, Sample), 5.0)
        m = sample.measurement
        assert m.specific_force_mps2[1] == pytest.approx(9.81, abs=0.2)  # hanging: along the rod toward P = +g
        assert len(m.leg_lengths_m) == 6 and len(m.piston_pressure_Pa) == 3
        assert m.joint_angles_rad[0] == m.encoder_counts[0] / (2**16 / (2 * math.pi))
        offsets = []
        while len(offsets) < 5:
            off, _ = _poll_until(link, lambda i: isinstance(i, ClockOffset), 3.0)
            offsets.append(off)
        rtts_ms = sorted(r / 1e6 for r in link.stats.rtts_ns)
        print(f"TIMESYNC: {len(rtts_ms)} round trips, min {rtts_ms[0]:.3f} ms, median {rtts_ms[len(rtts_ms) // 2]:.3f} "
              f"ms, max {rtts_ms[-1]:.3f} ms; offset {offsets[-1].offset_ns / 1e6:.3f} ms")
        assert 0 < offsets[-1].rtt_ns < 50e6
    finally:
        link.close()


def test_backend_goes_safe_on_heartbeat_timeout(emulator):  # noqa: F811
    """The backend's link layer + the adapter's state machine: a rig whose HEARTBEAT stops (its samples go on)."""
    port = emulator("--heartbeat-hz", "0.4")  # a HEARTBEAT every 2.5 s: gaps far over the 0.5 s timeout
    # Sensor timeout far out of reach: a loaded host pausing the emulator's samples for 20 ms must not be
    # the fault seen first; this test is about the heartbeat alone.
    link = RigLink(f"udp:127.0.0.1:{port}", LinkConfig(counts_per_rev=2**16, heartbeat_timeout_s=0.5,
                                                       sensor_timeout_s=10.0))
    cfg = safety.SafetyConfig(0.005, (-3.0, -3.0, -1.0), (3.0, 3.0, 1.0), 1e9, stale_periods=1000,
                              first_command_periods=1000)
    try:
        _poll_until(link, lambda i: isinstance(i, Sample) and link.last_heartbeat_s is not None, 8.0)
        state, out = safety.step(cfg, safety.INITIAL, safety.SafetyInputs(0.0, operator=safety.OperatorRequest.ARM))
        assert out.arm_state is safety.ArmState.ARMED
        armed_at = time.monotonic()
        fault, seen = _poll_until(link, lambda i: isinstance(i, Fault), 5.0)
        assert fault.kind == "heartbeat_timeout" and "HEARTBEAT" in fault.detail
        assert any(isinstance(i, Sample) for i in seen)  # the sensors were still coming: only the heartbeat died
        state, out = safety.step(cfg, state, safety.SafetyInputs(0.01, fault=f"rig link {fault.kind}: {fault.detail}"))
        assert out.arm_state is safety.ArmState.SAFE and out.u_applied == safety.ZERO_U and not out.load_holding_open
        assert any(e.kind == "safe_entered" and "HEARTBEAT" in e.detail for e in out.events)
        assert time.monotonic() - armed_at < 3.0
    finally:
        link.close()


@pytest.mark.parametrize("argv, expected", [
    (["run", "paper-c", "--backend", "mavlink"], "--time-mode lockstep refused with --backend mavlink"),
    (["run", "paper-c", "--time-mode", "real-time", "--backend", "mavlink", "--platform-rig", "udp:127.0.0.1:9"],
     "--platform-rig needs --rig"),
    (["run", "paper-c", "--time-mode", "real-time", "--rig", "udp:127.0.0.1:9"], "need --backend mavlink"),
    (["run", "paper-c", "--time-mode", "real-time", "--backend", "mavlink", "--signing-key", "abc"], "signing key"),
])
def test_hil_run_mavlink_bad_input_is_one_clear_line(argv, expected):
    p = subprocess.run([sys.executable, "-m", "hil.cli.main", *argv], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 2 and expected in p.stderr, p.stderr
    assert "Traceback" not in p.stderr


def test_platform_generator_with_hardware_refuses_lockstep():
    p = subprocess.run([sys.executable, "-m", "services.platform_generator", "--platform-rig", "udp:127.0.0.1:9",
                        "--time-mode", "lockstep", "--scenario", "paper-c"], capture_output=True, text=True, cwd=ROOT,
                       timeout=120)
    assert p.returncode == 2 and "refused with --platform-rig" in p.stderr and "Traceback" not in p.stderr, p.stderr


def test_quaternion_round_trip_and_ned_attitude():
    e = frames.Euler(0.05, -0.03, 0.2)
    assert frames.euler_from_quaternion(frames.quaternion_from_euler(e)) == pytest.approx(tuple(e))
    w, x, y, z = frames.quaternion_from_euler(frames.Euler(0.0, 0.0, math.pi / 2))  # yaw 90 deg about down
    assert (w, x, y, z) == pytest.approx((math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)))


def test_rig_mru_carries_the_mru_reading_bit_for_bit():
    """RIG_MRU's doubles are the measurement's MRU reading exactly; a sample without one reads NaN."""
    from hil.mavlink.link import mru_of

    m = dialect.module()
    mav = m.MAVLink(None, srcSystem=ids.RIG_SYSID, srcComponent=ids.RIG_COMPID)
    reading = (0.0123456789, -0.1234567890123, 0.00349, 0.1, -0.2, 0.031)
    msg = mav.parse_char(m.MAVLink_rig_mru_message(5000, *reading).pack(mav))
    assert msg.get_type() == "RIG_MRU" and mru_of(msg, 5000) == reading
    assert all(math.isnan(v) for v in mru_of(msg, 5005)) and all(math.isnan(v) for v in mru_of(None, 5000))


def test_the_rig_emulator_sends_its_mru_reading_as_rig_mru_over_udp():
    """One sample of an MRU session through the emulator's real UDP socket (no loop, no clock): RIG_MRU arrives
    with the sample's time and the measurement's reading, bit for bit, before its RIG_JOINT_SENSORS."""
    import socket as socket_mod

    from hil.mavlink.emulator import PlatformSetpoint, RigEmulator
    from hil.mavlink.link import mru_of
    from hil.plant import model as plant_model
    from hil.plant.mru import DeckTruth
    from hil.scenario.build import build
    from hil.scenario.schema import load_scenario
    from hil.sim.loop import sense_period

    with socket_mod.socket(socket_mod.AF_INET, socket_mod.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    setup = build(load_scenario("paper-c-pitch-mru-high-grade", ["duration_s=1"]))
    emu = RigEmulator(setup, f"udpin:127.0.0.1:{port}", log=lambda line: None)
    client = dialect.connect(f"udpout:127.0.0.1:{port}", source_system=ids.ADAPTER_SYSID,
                             source_component=ids.ADAPTER_COMPID, link_id=ids.ADAPTER_LINK_ID)
    try:
        client.mav.heartbeat_send(18, 8, 0, 0, 0)
        deadline = time.monotonic() + 5.0
        while not emu.conn.clients and time.monotonic() < deadline:  # the rig answers whom it has heard
            emu.conn.recv_match(blocking=True, timeout=0.05)
        state = plant_model.initial_state(setup.plant_packed, setup.initial_q)
        meas = sense_period(setup, emu.noise, 0.25, state, (0.0,) * 3, True, 0.01, 0.0, (1.0,) * 6,
                            deck_truth=DeckTruth(0.002, 0.01, 0.003, 0.01, 0.02, 0.004))
        truth = plant_model.truth(setup.plant_packed, state, 0.01)
        emu.send_sample(0.25, meas, PlatformSetpoint(), 50, truth, (0.0,) * 3, True)
        got = client.recv_match(type="RIG_MRU", blocking=True, timeout=5.0)
        assert got is not None and got.time_usec == 250000 and mru_of(got, 250000) == meas.mru
        assert all(math.isfinite(v) for v in meas.mru)
    finally:
        client.close()
        emu.close()
