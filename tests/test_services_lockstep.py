"""`hil run` in lockstep: real processes, a real Zenoh router on loopback, free ports.

Each test waits on lines the runner prints, or on process exit, with timeouts; never sleeps.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hil_process import ROOT, HilProcess

from hil.recording.reader import open_recording

SHORT = ["--set", "duration_s=3.0"]
DATA_FIELDS = {
    "plant/state": ("q", "qd", "tool_local", "tool_global", "u_applied", "spool", "p_piston", "cylinder_position",
                    "heave", "heave_rate", "heave_accel", "payload_global", "arm_state", "load_holding_open"),
    "controller/command": ("u", "measurement_seq"),
    "controller/status": ("x_ref", "xd_ref", "qd_ref", "lqr_accel", "lqr_velocity", "lqr_offset", "q4_estimate",
                          "q4_rate_estimate", "tool_measured", "valve_scale"),
    "plant/measurement": ("encoder_counts", "joint_angle", "telescope_position", "pendulum_gyro_rate",
                          "pendulum_specific_force", "p_piston", "platform_leg_length", "mru"),
}

pytestmark = pytest.mark.slow


class Runner(HilProcess):
    """`python -m hil.cli.main run ...` with its stdout lines in a queue."""

    def __init__(self, *args: str):
        super().__init__("run", *args)


def run_hil(*args: str, timeout_s: float = 120.0) -> tuple[int, str, str]:
    """`hil` to its end. The limit is for a hang, not for speed (a 3 s lockstep session took 47 s on a host
    loaded by real-time benchmarks); past it the runner gets SIGINT first, so that it stops its services and
    router (each in a session of its own: a SIGKILL of the runner alone would leave them running)."""
    proc = subprocess.Popen([sys.executable, "-m", "hil.cli.main", *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)
        try:
            proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
        raise
    return proc.returncode, out, err


def same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal element for element; NaN equals NaN (the MRU's reading of a session without one)."""
    return np.array_equal(a, b, equal_nan=a.dtype.kind == "f" and b.dtype.kind == "f")


def fields(path: Path, stream: str) -> dict[str, np.ndarray]:
    rec = open_recording(path)
    s = rec.stream(f"hil/local/{stream}")
    out = {name: np.asarray(s[name]) for name in DATA_FIELDS[stream]}
    out["header.t"] = np.asarray(s["header.t"])
    out["header.seq"] = np.asarray(s["header.seq"])
    return out


def test_lockstep_is_deterministic_and_equals_hil_sim(tmp_path):
    paths = [tmp_path / "a.mcap", tmp_path / "b.mcap"]
    for path in paths:
        code, out, err = run_hil("run", "paper-c", "--mode", "lockstep", "--out", str(path), *SHORT)
        assert code == 0, out + err
        assert "600/600 ticks" in out
    code, out, err = run_hil("sim", "paper-c", "--out", str(tmp_path / "sim.mcap"), "--quiet", *SHORT)
    assert code == 0, out + err
    for stream in DATA_FIELDS:
        a, b, sim = (fields(p, stream) for p in (*paths, tmp_path / "sim.mcap"))
        assert len(a["header.seq"]) == 600
        assert list(a["header.seq"]) == list(range(600))  # seq from 0, no gaps
        for name in a:
            assert same(a[name], b[name]), f"{stream}.{name} differs between two lockstep runs"
            if name == "header.seq" or stream == "plant/measurement" and name == "arm_state":
                continue
            assert same(a[name], sim[name]), f"{stream}.{name} differs from hil sim"
    # The recorder reported its file as it grew (recorder/status, 2 Hz), and it is in the file too.
    rec = open_recording(paths[0])
    status = rec.stream("hil/local/recorder/status")
    assert len(status) >= 1 and set(status["path"]) == {str(paths[0])}
    written = np.asarray(status["messages_written"])
    derived = len(rec.stream("hil/local/viz/crane_tf"))  # the records the recorder makes itself (the URDF's frames)
    assert np.all(np.diff(written) >= 0) and np.all(np.asarray(status["messages_received"]) + derived >= written)
    assert written[-1] <= sum(len(rec.stream(tp)) for tp in rec.topics)  # what the file holds, or less
    assert set(status["lost"]) == {0} and set(status["dropped"]) == {0}


@pytest.mark.parametrize("scenario, extra", [
    ("paper-c-pitch-surge", []), ("paper-c-pitch-mru-mid-grade", []),
    ("paper-c-pitch-mru-mid-grade", ["--set", "controller.prediction='ar'", "--set", "controller.prediction_min_fit_s=0.5",
                                     "--set", "controller.prediction_horizon_s=[0.005, 0.0025, 0.0125]"]),  # predicted
])
def test_lockstep_plays_a_pitching_surging_deck_as_hil_sim(tmp_path, scenario, extra):
    """The deck's whole in-plane motion through the services (platform/state carries the pose, the adapter's plant
    feels it, the controller measures it from the legs or from the adapter's MRU on plant/measurement, and predicts
    it): the same numbers as `hil sim`'s compiled loop."""
    short = ["--set", "duration_s=2.0", *extra]
    code, out, err = run_hil("run", scenario, "--mode", "lockstep", "--out", str(tmp_path / "run.mcap"), *short)
    assert code == 0, out + err
    code, out, err = run_hil("sim", scenario, "--out", str(tmp_path / "sim.mcap"), "--quiet", *short)
    assert code == 0, out + err
    for stream in DATA_FIELDS:
        a, sim = fields(tmp_path / "run.mcap", stream), fields(tmp_path / "sim.mcap", stream)
        assert list(a["header.seq"]) == list(range(400))
        for name in a:
            if name == "header.seq" or stream == "plant/measurement" and name == "arm_state":
                continue
            assert same(a[name], sim[name]), f"{stream}.{name} differs from hil sim"


@pytest.mark.parametrize("link", ["peer", "mesh"])
def test_peer_links_give_the_same_numbers_as_hil_sim(tmp_path, link):
    code, out, err = run_hil("run", "paper-c", "--mode", "lockstep", "--loop-link", link,
                             "--out", str(tmp_path / "run.mcap"), *SHORT)
    assert code == 0, out + err
    code, out, err = run_hil("sim", "paper-c", "--out", str(tmp_path / "sim.mcap"), "--quiet", *SHORT)
    assert code == 0, out + err
    for stream in DATA_FIELDS:
        a, sim = fields(tmp_path / "run.mcap", stream), fields(tmp_path / "sim.mcap", stream)
        assert list(a["header.seq"]) == list(range(600)), f"{stream}: lost or doubled over the {link} links"
        for name in a:
            if name == "header.seq" or stream == "plant/measurement" and name == "arm_state":
                continue
            assert same(a[name], sim[name]), f"{stream}.{name} differs from hil sim ({link} links)"


def _start_long_run(tmp_path, *extra: str) -> tuple[Runner, int]:
    runner = Runner("paper-c", "--mode", "lockstep", "--out", str(tmp_path / "run.mcap"),
                    "--set", "duration_s=30.0", *extra)
    pid = int(runner.wait_line(r"started controller pid=(\d+)", 20).group(1))
    while float(runner.wait_line(r"progress t=([0-9.]+)", 20).group(1)) < 0.5:
        pass
    return runner, pid


def test_adapter_goes_safe_when_the_controller_is_killed(tmp_path):
    runner, pid = _start_long_run(tmp_path)
    os.kill(pid, signal.SIGKILL)
    code = runner.finish(30)
    assert code == 1
    assert "controller" in runner.stderr and "-9" in runner.stderr, runner.stderr
    rec = open_recording(tmp_path / "run.mcap")  # closed cleanly by the recorder: a valid file
    events = [(e.source, e.kind, e.detail) for e in rec.stream("hil/local/events")]
    assert ("plant", "liveliness_lost") in {(s, k) for s, k, _ in events}, events
    safe = [d for s, k, d in events if s == "plant" and k == "safe_entered"]
    assert safe and "liveliness" in safe[0]
    states = rec.stream("hil/local/plant/state")
    arm = list(states["arm_state"])
    assert arm[0] == "ARMED" and arm[-1] == "SAFE"
    assert np.all(np.asarray(states["u_applied"])[-1] == 0.0)
    assert not list(states["load_holding_open"])[-1]


def test_stalled_controller_ends_the_run_with_a_timeout_alarm(tmp_path):
    runner, pid = _start_long_run(tmp_path, "--tick-timeout-s", "0.5")
    os.kill(pid, signal.SIGSTOP)
    stopped_at = time.monotonic()
    try:
        code = runner.finish(30)
    finally:
        try:
            os.kill(pid, signal.SIGCONT)
        except ProcessLookupError:
            pass
    assert code == 1
    assert time.monotonic() - stopped_at < 15
    assert "lockstep timeout" in runner.stderr and "controller not answering" in runner.stderr, runner.stderr
    rec = open_recording(tmp_path / "run.mcap")
    kinds = {(e.source, e.kind) for e in rec.stream("hil/local/events")}
    assert ("plant", "lockstep_timeout") in kinds and ("plant", "safe_entered") in kinds
    ticks = [(t.phase, t.detail) for t in rec.stream("hil/local/lockstep/tick")]
    assert ticks[-1][0] == "aborted" and "controller" in ticks[-1][1]


def test_a_sigterm_to_hil_run_stops_every_service_it_started(tmp_path):
    runner = Runner("paper-c", "--mode", "lockstep", "--out", str(tmp_path / "run.mcap"), "--set", "duration_s=60")
    pids = {}
    while len(pids) < 4:
        m = runner.wait_line(r"started (\w+) pid=(\d+)", 60)
        pids[m.group(1)] = int(m.group(2))
    runner.wait_line(r"progress t=", 60)
    runner.process.send_signal(signal.SIGTERM)
    assert runner.finish(30) == 130, runner.stderr
    for name, pid in pids.items():  # the runner waited for each: none is left running (nor a zombie of ours)
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)


def test_every_event_of_a_session_is_in_its_recording_from_each_services_first(tmp_path):
    """Events put before the recorder's subscription reached a service (its service_started) are recorded
    all the same (the recorder asks every publisher's cache for what came before), so are the last ones
    (the recorder stops after the others), and nothing is stated lost."""
    out = tmp_path / "events.mcap"
    inject = 'events=[{at_s=1.0, kind="inject", spec={kind="sine", amplitude_m=0.05, frequency_hz=0.6, ramp_s=1.0}, fade_s=1.0}]'
    code, said, err = run_hil("run", "paper-c", "--mode", "lockstep", "--out", str(out), *SHORT, "--set", inject)
    assert code == 0, said + err
    rec = open_recording(out)
    events = [(e.source, e.kind) for e in rec.stream("hil/local/events")]
    started = {source for source, kind in events if kind == "service_started"}
    assert started == {"recorder", "platform", "plant", "controller"}, events
    stopped = {source for source, kind in events if kind == "service_stopped"}
    assert stopped == {"platform", "plant", "controller"}, events  # the recorder's own is after its file closed
    assert ("platform", "profile_started") in events, events
    loss = json.loads(rec.metadata["hil.sync"]["loss"])
    assert not loss.get("gaps"), loss
