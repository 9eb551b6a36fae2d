"""Ship to ship: the tool point follows a point on a second platform (its own generator service, target/state).

The pure follower (crane_controller.target_follow) analytically; `hil sim`'s compiled loop against the Python loop,
and a lockstep `hil run` and `hil up` (one host, one agent) against `hil sim`, bit for bit; a stale target (a dropout of target/state, a killed target
generator) held, then the move ended with events and no step; a target profile beyond its platform's envelope
refused before anything moves; `hil review` of a short recording. Real processes on loopback; no sleeps.
"""
from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from hil_process import ROOT, HilProcess, LineProcess, hil_in_process
from test_services_lockstep import DATA_FIELDS, fields, run_hil, same

from crane_controller.target_follow import (
    ENDED,
    FOLLOWING,
    HOLDING,
    TRACK_START,
    FollowParams,
    TargetSample,
    follow,
    point_motion,
)
from crane_controller.trajectory import hold
from hil.recording.reader import open_recording
from hil.scenario.build import build
from hil.scenario.schema import load_scenario

SHORT = ["--set", "duration_s=3.0"]
# The reference put back into W through the true pose is exact without the leg noise, and it is the held target
# alone without the swing damping's offset (which settles the payload about it).
NOISELESS = ["--set", "plant.sensor_noise=false", "--set", "controller.swing_damping='off'"]
PARAMS = FollowParams(stale_after_s=0.015, hold_s=0.5, resume_s=1.0)
DT = 0.005


def _pose(t: float) -> tuple[float, ...]:
    """surge, heave, pitch and their rates and accelerations of a smooth test motion."""
    w1, w2, w3 = 1.3, 2.1, 0.7
    return (0.02 * math.sin(w1 * t), 0.05 * math.cos(w2 * t), 0.03 * math.sin(w3 * t + 0.4),
            0.02 * w1 * math.cos(w1 * t), -0.05 * w2 * math.sin(w2 * t), 0.03 * w3 * math.cos(w3 * t + 0.4),
            -0.02 * w1 * w1 * math.sin(w1 * t), -0.05 * w2 * w2 * math.cos(w2 * t),
            -0.03 * w3 * w3 * math.sin(w3 * t + 0.4))


def test_the_point_moves_as_the_rigid_transform_and_its_rates_are_its_derivatives():
    point = (0.3, 0.25)
    h = 1e-5
    for t in (0.0, 0.37, 1.9):
        x, z, pitch, *_ = _pose(t)
        pos, vel, acc = point_motion(point, *_pose(t))
        phi = -pitch  # the rigid transform of the point on the deck, in the crane's plane (docs/conventions.md)
        expected = (x + math.cos(phi) * point[0] - math.sin(phi) * point[1] - point[0],
                    z + math.sin(phi) * point[0] + math.cos(phi) * point[1] - point[1])
        assert pos == pytest.approx(expected, abs=1e-15)
        (p1, v1, _), (p0, v0, _) = point_motion(point, *_pose(t + h)), point_motion(point, *_pose(t - h))
        assert vel == pytest.approx([(p1[i] - p0[i]) / (2 * h) for i in range(2)], abs=1e-8)
        assert acc == pytest.approx([(v1[i] - v0[i]) / (2 * h) for i in range(2)], abs=1e-7)


def _sample(t: float) -> TargetSample:
    return TargetSample(t, (0.01 * math.sin(t), 0.02 * math.cos(t)), (0.01 * math.cos(t), -0.02 * math.sin(t)),
                        (-0.01 * math.sin(t), -0.02 * math.cos(t)))


def _play(samples_of, ticks: int):
    """Run the follower over `ticks` periods, sample_of(k) the newest sample at tick k (None: none yet)."""
    track, ref0 = TRACK_START, hold((1.2, 0.9)).at(0.0)
    out, events, modes = [], [], []
    for k in range(ticks):
        t = k * DT
        track, ref, event = follow(PARAMS, track, t, samples_of(k), ref0)
        out.append(ref)
        modes.append(track.mode)
        if event is not None:
            events.append((k, event[0]))
    return out, events, modes


def test_a_fresh_target_is_followed_with_its_velocity_and_acceleration_as_feed_forward():
    out, events, modes = _play(lambda k: _sample(k * DT), 50)
    assert not events and set(modes) == {FOLLOWING}
    for k, ref in enumerate(out):
        s = _sample(k * DT)
        assert ref.position_m == (1.2 + s.position_m[0], 0.9 + s.position_m[1])
        assert ref.velocity_mps == s.velocity_mps and ref.accel_mps2 == s.accel_mps2


def test_a_stale_target_is_held_still_then_the_move_ends_for_good():
    last_fresh = 100  # samples stop after tick 100: the newest stays the one of tick 100
    out, events, modes = _play(lambda k: _sample(min(k, last_fresh) * DT), 400)
    stale_tick = last_fresh + 4  # 0.015 s of age allowed: stale at 0.02 s
    lost_tick = stale_tick + int(round(PARAMS.hold_s / DT))
    assert events == [(stale_tick, "target_stale"), (lost_tick, "target_lost")]
    assert modes[stale_tick - 1] == FOLLOWING and modes[stale_tick] == HOLDING and modes[lost_tick] == ENDED
    held = out[stale_tick - 1].position_m
    for ref in out[stale_tick:]:  # held in W: the last target, standing still, for ever after the end
        assert ref.position_m == held and ref.velocity_mps == (0.0, 0.0) and ref.accel_mps2 == (0.0, 0.0)
    # Fresh samples after the end change nothing: an ended move stays ended.
    _, events_after, modes_after = _play(lambda k: _sample(min(k, last_fresh) * DT if k < lost_tick + 5 else k * DT),
                                         lost_tick + 50)
    assert modes_after[-1] == ENDED and [e for _, e in events_after] == ["target_stale", "target_lost"]


def test_a_target_back_within_the_hold_is_blended_in_without_a_step():
    gap = range(100, 160)  # 0.3 s without a fresh sample, shorter than the hold
    out, events, modes = _play(lambda k: _sample((99 if k in gap else k) * DT), 500)
    assert [e for _, e in events] == ["target_stale", "target_resumed"]
    resume = next(k for k, e in events if e == "target_resumed")
    steps = [max(abs(b.position_m[i] - a.position_m[i]) for i in range(2)) for a, b in zip(out, out[1:])]
    s = _sample(resume * DT)
    offset = max(abs(out[resume - 1].position_m[0] - 1.2 - s.position_m[0]),
                 abs(out[resume - 1].position_m[1] - 0.9 - s.position_m[1]))
    assert offset > 3e-3  # what a resume without the blend would jump by
    assert max(steps) < 2.5e-4  # no jump anywhere: the target's own ~0.02 m/s over a period, plus the blend's
    assert out[resume].position_m == pytest.approx(out[resume - 1].position_m, abs=1e-9)  # starts at the held point
    k_end = resume + int(PARAMS.resume_s / DT) + 2
    s = _sample(k_end * DT)  # the blend is over: on the target again
    assert out[k_end].position_m == pytest.approx((1.2 + s.position_m[0], 0.9 + s.position_m[1]), abs=1e-15)


def test_a_target_profile_beyond_its_platforms_envelope_is_refused_before_anything_moves():
    code, said, err = run_hil("run", "ship-to-ship", "--mode", "lockstep", "--set", "target.spec.hs_m=6.0",
                             "--set", "target.spec.ramp_s=0.5", *SHORT)
    assert code == 2, said + err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "target.spec" in lines[0] and "EM1500 envelope" in lines[0], err
    assert "router" not in said  # refused before a process started
    code, said, err = run_hil("sim", "ship-to-ship", "--set", "target.point_m=[0.0, nan]", *SHORT)
    assert code == 2 and "target.point_m" in err and len(err.strip().splitlines()) == 1, said + err


def test_the_compiled_loop_plays_ship_to_ship_as_the_python_loop_bit_for_bit():
    from hil.sim import compiled, loop
    from hil.review.series import SeriesCollector

    setup = build(load_scenario("ship-to-ship", ["duration_s=2.0"]))
    collector = SeriesCollector(400, setup.plant.rig.geometry.base_offset_m)
    loop.run(setup, collector)
    python = collector.series()
    _, fast = compiled.run(setup)
    for name in ("tool_global_m", "x_ref_local_m", "u", "q", "target_m"):
        assert np.array_equal(getattr(python, name), getattr(fast, name)), name
    assert np.max(np.abs(fast.target_m)) > 1e-4  # the target moves (its ramp-in), so the test can fail


@pytest.fixture(scope="module")
def sim_recording(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("s2s-sim") / "sim.mcap"
    code, said, err = run_hil("sim", "ship-to-ship", "--out", str(out), "--quiet", *SHORT)
    assert code == 0, said + err
    return out


@pytest.fixture(scope="module")
def lockstep_and_sim(tmp_path_factory, sim_recording):
    out = tmp_path_factory.mktemp("s2s")
    code, said, err = run_hil("run", "ship-to-ship", "--mode", "lockstep", "--out", str(out / "ls.mcap"), *SHORT)
    assert code == 0 and "600/600 ticks" in said, said + err
    return out / "ls.mcap", sim_recording


@pytest.mark.slow
def test_lockstep_ship_to_ship_is_hil_sim_bit_for_bit_with_both_platforms_recorded(lockstep_and_sim):
    ls, sim = (open_recording(p) for p in lockstep_and_sim)
    for stream, names in {"target/state": ("position", "orientation_rpy", "velocity", "acceleration", "leg_length",
                                           "header.t"),
                          "platform/state": ("position", "orientation_rpy", "header.t"),
                          "controller/status": ("x_ref", "xd_ref", "qd_ref"), "controller/command": ("u",),
                          "plant/state": ("q", "qd", "tool_global")}.items():
        a, b = ls.stream(f"hil/local/{stream}"), sim.stream(f"hil/local/{stream}")
        assert len(b) == 600 and len(a) >= 600, stream
        for name in names:
            assert np.array_equal(np.asarray(a[name])[:600], np.asarray(b[name])), f"{stream}.{name}"
    # the target's platform is its own, not the crane's
    assert not np.array_equal(np.asarray(ls.stream("hil/local/target/state")["position"])[:600],
                              np.asarray(ls.stream("hil/local/platform/state")["position"])[:600])


@pytest.mark.slow
def test_review_shows_the_relative_motion_and_the_residual(lockstep_and_sim, tmp_path):
    code, said, err = run_hil("review", str(lockstep_and_sim[0]), "--out-dir", str(tmp_path), "--quiet")
    assert code == 0, said + err
    values = {line.split()[0]: line.split()[1] for line in said.splitlines() if line.startswith("S2S_")}
    assert float(values["S2S_relative_motion_rms_mm"]) > 1.0  # the ramp-in of both vessels
    ratio = float(values["S2S_relative_error_rms_mm"]) / float(values["S2S_relative_motion_rms_mm"])
    assert float(values["S2S_error_over_motion"]) == pytest.approx(ratio, rel=1e-5)
    assert (tmp_path / "ship_to_ship_relative.png").stat().st_size > 10_000


TARGET_FIELDS = ("position", "orientation_rpy", "velocity", "acceleration", "leg_length", "header.t")


def _one_host_manifest(tmp_path: Path, endpoint: str, out: Path) -> Path:
    """Ship to ship on one host ("h1", loopback) under one agent: the target's generator placed like the others.
    The session is `hil sim`'s ("local"): its streams' keys are the same."""
    path = tmp_path / "s2s.toml"
    path.write_text(f'[session]\nname = "local"\nscenario = "ship-to-ship"\ntime_mode = "lockstep"\n'
                    f'set = {json.dumps([item for item in SHORT if item != "--set"])}\n'
                    'tick_timeout_s = 10.0\n'  # a service starved on a loaded host waits, never ends the run
                    f'[operator]\nconnect = ["{endpoint}"]\n[routers.lab]\nhost = "h1"\nlisten = ["{endpoint}"]\n'
                    f'[hosts.h1]\nconnect = ["{endpoint}"]\n'
                    f'services = ["recorder", "platform", "target", "plant", "controller"]\n'
                    f'[services.recorder]\nout = "{out}"\n')
    return path


@pytest.mark.slow
def test_hil_up_places_the_targets_generator_and_plays_ship_to_ship_as_hil_sim(sim_recording, tmp_path, free_port):
    """`hil up` of a ship-to-ship manifest in lockstep (a router, one agent, loopback): the agent starts the target's
    generator, `hil status` lists it, the controller's ticks wait for its states as under `hil run`, and the
    recording is `hil sim`'s bit for bit, target/state with every seq."""
    endpoint, out = f"tcp/127.0.0.1:{free_port()}", tmp_path / "up.mcap"
    manifest = _one_host_manifest(tmp_path, endpoint, out)
    procs = [LineProcess([sys.executable, "-m", "hil.transport.router", "--listen", endpoint, "--lease-ms", "1000",
                          "--site", "lab"])]
    try:
        procs[0].wait_line(r"^ready ", 30)
        procs.append(LineProcess([sys.executable, "-m", "hil.cli.main", "agent", "--host", "h1", "--connect", endpoint,
                                  "--log-dir", str(tmp_path / "agent")]))
        procs[1].wait_line(r"^ready agent ", 30)
        status = hil_in_process("status", "--manifest", str(manifest), "--window-s", "0.2")
        assert "target not started" in status.stdout + status.stderr, status.stdout + status.stderr  # placed, known
        code, said, err = run_hil("up", str(manifest))
    finally:
        for proc in reversed(procs):  # the agent on SIGTERM stops whatever it still runs
            proc.process.terminate()
            try:
                proc.process.wait(20)
            except subprocess.TimeoutExpired:
                proc.process.kill()
                proc.process.wait(10)
    assert code == 0 and "600/600 ticks" in said, said + err
    assert re.search(r"^started target on h1 pid=\d+$", said, re.M), said
    assert "lockstep_timeout" not in said, said
    up, sim = open_recording(out), open_recording(sim_recording)
    target = up.stream("hil/local/target/state")
    assert list(target["header.seq"]) == list(range(len(target))) and len(target) >= 600  # every seq, none twice
    for stream, names in {"target/state": TARGET_FIELDS, "platform/state": TARGET_FIELDS}.items():
        a, b = up.stream(f"hil/local/{stream}"), sim.stream(f"hil/local/{stream}")
        assert len(b) == 600, stream
        for name in names:
            assert np.array_equal(np.asarray(a[name])[:600], np.asarray(b[name])), f"{stream}.{name}"
    for stream in DATA_FIELDS:
        a, b = fields(out, stream), fields(sim_recording, stream)
        assert list(a["header.seq"]) == list(range(600)), stream
        for name in a:
            if name == "header.seq" or stream == "plant/measurement" and name == "arm_state":
                continue
            assert same(a[name], b[name]), f"{stream}.{name} differs from hil sim"
    assert np.max(np.abs(np.asarray(target["position"])[:600])) > 1e-4  # the target moves: the test can fail


STOP_S = 2.0  # the SIGSTOP's length, under the tick timeout below


@pytest.mark.slow
def test_a_paused_target_generator_pauses_the_lockstep_session_bit_for_bit(lockstep_and_sim, tmp_path):
    out = tmp_path / "paused.mcap"
    proc = HilProcess("run", "ship-to-ship", "--mode", "lockstep", "--out", str(out), *SHORT, "--tick-timeout-s", "4")
    pid = int(proc.wait_line(r"^started target pid=(\d+)", 60).group(1))
    proc.wait_line(r"^all services ready", 90)  # stopped now, it cannot have sent state 0: tick 0 waits for it
    os.kill(pid, signal.SIGSTOP)
    try:
        threading.Event().wait(STOP_S)  # the fault's length, not a wait for anything
    finally:
        os.kill(pid, signal.SIGCONT)
    assert proc.finish(90) == 0, proc.said()
    assert "600/600 ticks" in proc.said() and "lockstep_timeout" not in proc.said()
    paused, sim = open_recording(out), open_recording(lockstep_and_sim[1])
    for stream, names in {"target/state": ("position", "velocity", "acceleration"), "controller/status": ("x_ref",),
                          "controller/command": ("u",), "plant/state": ("q", "tool_global")}.items():
        a, b = paused.stream(f"hil/local/{stream}"), sim.stream(f"hil/local/{stream}")
        for name in names:
            assert np.array_equal(np.asarray(a[name])[:600], np.asarray(b[name])), f"{stream}.{name}"


def _events(rec) -> list[tuple[float, str, str]]:
    ev = rec.stream("hil/local/events")
    return [(float(t), k, d) for t, k, d in zip(ev["header.t"], ev["kind"], ev["detail"])]


def _reference_in_w(rec) -> tuple[np.ndarray, np.ndarray]:
    """t and the controller's reference put back into W through the platform's pose (docs/conventions.md): each
    status with the platform state of its instant (the controller's in lockstep), else the newest before it (real
    time's rule)."""
    status = rec.stream("hil/local/controller/status").by_header_time()
    plat = rec.stream("hil/local/platform/state").by_header_time()
    t_s, t_plat = np.asarray(status["header.t"]), np.asarray(plat["header.t"])
    at = np.clip(np.searchsorted(t_plat, t_s + 1e-9, side="right") - 1, 0, len(t_plat) - 1)
    x_l = np.asarray(status["x_ref"])
    pos, rpy = np.asarray(plat["position"])[at], np.asarray(plat["orientation_rpy"])[at]
    r0 = np.array([0.0, 0.25])  # the reference rig's base offset
    phi = -rpy[:, 1]
    a = x_l + r0
    w = np.column_stack([np.cos(phi) * a[:, 0] - np.sin(phi) * a[:, 1], np.sin(phi) * a[:, 0] + np.cos(phi) * a[:, 1]])
    return t_s, w - r0 + pos[:, [0, 2]]


@pytest.mark.slow
def test_a_stale_target_is_held_then_the_move_ends_safely_with_events(tmp_path):
    out = tmp_path / "stale.mcap"
    faults = ('events=[{at_s=0.8, kind="stream_fault", stream="target/state", dropout=true, duration_s=0.2}, '
              '{at_s=1.5, kind="stream_fault", stream="target/state", dropout=true, duration_s=1.0}]')
    code, said, err = run_hil("run", "ship-to-ship", "--mode", "lockstep", "--out", str(out), *SHORT, *NOISELESS,
                              "--set", faults)
    assert code == 0 and "600/600 ticks" in said, said + err
    rec = open_recording(out)
    kinds = [(t, k) for t, k, _ in _events(rec) if k.startswith("target_")]
    assert [k for _, k in kinds] == ["target_stale", "target_resumed", "target_stale", "target_lost"]
    (t_stale, _), _, (t_stale2, _), (t_lost, _) = kinds
    assert t_stale == pytest.approx(0.815) and t_stale2 == pytest.approx(1.515)  # 3 periods old is still fresh
    assert t_lost == pytest.approx(t_stale2 + 0.5)  # the hold's bound (target.stale_hold_s)
    t, ref_w = _reference_in_w(rec)
    held = ref_w[t >= t_stale2 - 1e-9]
    assert np.max(np.abs(held - held[0])) < 1e-6  # held still in W through the hold and after the end
    assert np.max(np.abs(np.diff(ref_w, axis=0))) < 1e-3  # never a jump: not at the hold, the resume or the end
    status = [line for line in said.splitlines() if line.startswith("hil run: ended")]
    assert status and "ARMED" in status[0] and "SAFE" not in status[0]
    # The controller replayed on the recorded inputs (target/state by its seq) gives the recorded commands exactly.
    code, said, err = run_hil("replay", str(out), "--controller", "--quiet")
    assert code == 0 and "max |du| = 0.000e+00" in said, said + err


@pytest.mark.slow
def test_a_killed_target_generator_is_held_then_the_move_ends(tmp_path):
    out = tmp_path / "kill.mcap"
    code, said, err = run_hil("run", "ship-to-ship", "--mode", "lockstep", "--out", str(out), *SHORT, *NOISELESS,
                              "--set", 'events=[{at_s=1.0, kind="kill", service="target"}]')
    assert code == 0 and "600/600 ticks" in said, said + err
    assert "target exited with -9" in said + err  # as planned: said, not a failure
    rec = open_recording(out)
    events = _events(rec)
    assert any(k == "fault" and "target killed at t = 1.0000 s" in d for _, k, d in events)
    kinds = [(t, k) for t, k, _ in events if k.startswith("target_")]
    assert [k for _, k in kinds] == ["target_stale", "target_lost"]
    assert kinds[1][0] - kinds[0][0] == pytest.approx(0.5)
    t, ref_w = _reference_in_w(rec)
    assert np.max(np.abs(np.diff(ref_w, axis=0))) < 1e-3
    after = ref_w[t >= kinds[0][0] - 1e-9]
    assert np.max(np.abs(after - after[0])) < 1e-6
    assert len(rec.stream("hil/local/target/state")) < 220  # it died at its state of t = 1 s (states ~0..201)


@pytest.mark.slow
def test_a_target_killed_in_real_time_is_held_then_the_move_ends_and_the_adapter_stays_armed(tmp_path, free_port):
    """The same kill on the wall clock: the controller's newest target state ages (its generator's liveliness
    gone), so the reference holds, then the move ends half a second later; nothing of the loop faults."""
    from test_realtime_support import Session, unexplained_safe

    out = tmp_path / "rt-kill.mcap"
    s = Session(free_port(), out, *NOISELESS, "--set", 'events=[{at_s=1.0, kind="kill", service="target"}]',
                scenario="ship-to-ship", duration_s=3.0)
    try:
        code = s.finish(120)
    finally:
        s.release()
    said = "".join(s.stdout) + s.stderr
    assert code == 0 and "target exited with -9" in said, said  # as planned: said, not a failure
    rec = open_recording(out)
    assert not unexplained_safe(rec), unexplained_safe(rec)
    events = _events(rec)
    kinds = [(t, k) for t, k, _ in events if k.startswith("target_")]
    assert [k for _, k in kinds][-2:] == ["target_stale", "target_lost"], kinds
    stale_t, lost_t = kinds[-2][0], kinds[-1][0]
    # judged at the controller's ticks: a loaded host may skip some (5 periods of room)
    assert 1.0 <= stale_t < 1.2 and lost_t - stale_t == pytest.approx(0.5, abs=0.026), kinds
    t, ref_w = _reference_in_w(rec)
    after = ref_w[t >= lost_t]
    drift_m = np.max(np.abs(after - after[0]), axis=1)
    # Held in W after the end. The pose each status is put back into W with is the newest platform state at its
    # instant; on a loaded host the controller may have taken an older one (a period of deck motion, mm): so most,
    # not all, match to 1e-6 m.
    assert len(after) > 100 and np.mean(drift_m < 1e-6) > 0.9 and np.max(drift_m) < 0.01, drift_m.max()
    states = rec.stream("hil/local/plant/state")
    armed = [a for tt, a in zip(states["header.t"], states["arm_state"]) if tt >= stale_t]
    assert armed and set(armed) == {"ARMED"}, set(armed)


def test_the_shipped_scenario_is_ship_to_ship():
    setup = build(load_scenario("ship-to-ship", ["duration_s=1.0"]))
    sc = setup.scenario
    assert setup.target is not None and sc.target.spec.seed != sc.platform.spec.seed  # independent seas
    assert (sc.target.spec.hs_m, sc.target.spec.tp_s, sc.target.spec.scale) == (2.5, 8.0, 10.0)
    assert (sc.platform.spec.hs_m, sc.platform.spec.tp_s, sc.platform.spec.scale) == (2.5, 8.0, 10.0)
    assert (ROOT / "hil" / "scenarios" / "ship-to-ship.toml").exists()


def test_the_controller_takes_only_a_whole_target_state_of_its_own_stream():
    import platform_motion as pm
    from hil.messages import codec
    from hil.messages.heave_hil_pb2 import PlatformState
    from hil.sim.target import target_sample, target_sample_of_message
    from services.controller import target_in

    target = build(load_scenario("ship-to-ship", ["duration_s=10.0"])).target
    st = pm.platform_state_at(target.profile, target.geometry, 7.0)
    good = codec.platform_state(codec.header(7.0, 1400, "b", 1, "target/state"), st, "", False)
    # What the service decodes is what hil sim computes, to the bit.
    assert target_sample_of_message(target.point_m, target_in(good)) == target_sample(target.point_m, 7.0, st)
    assert target_in(good, limits=target.envelope.limits()).position[2] == st.pose.z_m  # within its platform's limits
    other = codec.platform_state(codec.header(7.0, 1400, "b", 1, "platform/state"), st, "", False)
    no_pose = PlatformState.FromString(good)
    for name in ("position", "orientation_rpy", "velocity", "acceleration"):
        no_pose.ClearField(name)
    nan = PlatformState.FromString(good)
    nan.position[2] = math.nan
    far = PlatformState.FromString(good)
    far.position[2] = 10.0  # m: no platform of ours heaves so far
    with pytest.raises(codec.BadInput, match="heave position 10 m is beyond"):
        target_in(far.SerializeToString(), limits=target.envelope.limits())
    for bad, why in ((other, "platform/state"), (no_pose.SerializeToString(), "pose"),
                     (nan.SerializeToString(), "not finite"),
                     (b"\xff\xfe garbage", None)):
        with pytest.raises(codec.BadInput, match=why):
            target_in(bad)
