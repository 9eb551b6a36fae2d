"""The fault matrix's own rows (tests/fault_matrix.py): a fault of one service in a real session, what
the plant did, what the file kept, what the operator was told, whether it re-arms.

Real processes (`hil run`, its router, the four services) on an explicit loopback port. A row waits on
printed lines and events; the only fixed wait is the SIGSTOP's own length (the fault itself). With
$HIL_FAULT_RESULTS set, each row writes its numbers there (tools/fault_table.py renders them).
"""
from __future__ import annotations

import json
import os
import re
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from fault_matrix import LOCKSTEP_TICK_TIMEOUT_S, LS, RT, STOP_S, by_id, markdown, matrix_rows
from hil_process import ROOT, HilProcess, LineProcess
from test_realtime_support import Session, not_armed_is_still, segments, unexplained_safe
from test_services_lockstep import DATA_FIELDS, fields, run_hil

from hil.recording.reader import open_recording

DT = 0.005
RT_DURATION_S = 6.0
RT_LONGER_S = {"real-time-recorder-kill": 9.0}  # room for the orderly end's 5 s ramp after the kill
LS_DURATION_S = 8.0
RECORDED = ("plant/state", "plant/measurement", "controller/command", "platform/state")


def test_the_page_is_the_table_and_every_proof_exists():
    page = (ROOT / "docs" / "faults.md").read_text()
    assert markdown() in page, "docs/faults.md: regenerate it with `.venv/bin/python tools/fault_table.py`"
    for row in by_id().values():
        if not row.proof:
            continue
        module, _, name = row.proof.partition("::")
        source = (ROOT / "tests" / module).read_text()
        assert f"def {name.split('[')[0]}(" in source, f"{row.id}: no test {row.proof}"


@pytest.fixture(scope="module")
def undisturbed(tmp_path_factory) -> Path:
    """`hil sim` of the lockstep rows' scenario: what a paused lockstep run must equal bit for bit."""
    out = tmp_path_factory.mktemp("sim") / "sim.mcap"
    code, said, err = run_hil("sim", "paper-c", "--out", str(out), "--quiet", "--set", f"duration_s={LS_DURATION_S}")
    assert code == 0, said + err
    return out


def rearm(proc: Session, timeout_s: float = 15.0) -> None:
    """The operator's `hil arm`, again while the router is still catching up (its clients reconnecting)."""
    deadline = time.monotonic() + timeout_s
    while True:
        arm = proc.hil("arm")
        if arm.returncode == 0 and "armed" in arm.stdout:
            return
        assert time.monotonic() < deadline, arm.stdout + arm.stderr


class Run:
    """A `hil run` of one row: its pids (router included), the fault, and what it printed."""

    def __init__(self, mode: str, port: int, out: Path, duration_s: float | None = None):
        self.mode, self.out = mode, out
        if mode == RT:
            self.proc = Session(port, out, duration_s=duration_s or RT_DURATION_S)
        else:
            self.proc = HilProcess("run", "paper-c", "--mode", "lockstep", "--out", str(out),
                                   "--listen", f"tcp/127.0.0.1:{port}", "--set", f"duration_s={LS_DURATION_S}",
                                   "--tick-timeout-s", str(LOCKSTEP_TICK_TIMEOUT_S))
            self.proc.endpoint = f"tcp/127.0.0.1:{port}"
        self.pids = {"router": int(self.proc.wait_line(r"^router \S+ pid=(\d+)", 30).group(1))}
        while len(self.pids) < 5:
            m = self.proc.wait_line(r"^started (\w+) pid=(\d+)", 30)
            self.pids[m.group(1)] = int(m.group(2))
        self.proc.wait_line(r"^running \d+ ticks", 60)
        while float(self.proc.wait_line(r"^progress t=([0-9.]+)", 30).group(1)) < 1.5:
            pass

    def fault(self, service: str, fault: str) -> None:
        pid = self.pids[service]
        self.fault_ns = time.time_ns()
        if fault == "kill -9":
            os.kill(pid, signal.SIGKILL)
            return
        os.kill(pid, signal.SIGSTOP)
        try:
            threading.Event().wait(STOP_S)  # the fault's length, not a wait for anything
        finally:
            os.kill(pid, signal.SIGCONT)

    def finish(self) -> int:
        self.code = self.proc.finish(90)
        self.ended_ns = time.time_ns()
        self.said = "".join(self.proc.stdout) + self.proc.stderr
        return self.code

    def release(self) -> None:
        if isinstance(self.proc, Session):
            self.proc.release()
        elif self.proc.process.poll() is None:
            self.proc.process.send_signal(signal.SIGINT)
            self.proc.process.wait(30)


def gapless(rec, session: str = "local") -> dict[str, int]:
    """Each recorded stream's samples, asserting seq runs without a gap from its first; nothing stated lost."""
    counts = {}
    for stream in RECORDED:
        seq = np.asarray(rec.stream(f"hil/{session}/{stream}")["header.seq"], dtype=np.int64)
        assert len(seq) and np.array_equal(seq, np.arange(seq[0], seq[0] + len(seq))), f"{stream}: seq has gaps"
        counts[stream] = len(seq)
    assert not rec.losses, rec.damage_lines()
    loss = json.loads(rec.metadata["hil.sync"]["loss"])
    assert loss["lost_samples"] == 0 and not loss["gaps"], loss
    return counts


def events_of(rec) -> list[tuple[float, str, str, str]]:
    return [(e.header.t, e.source, e.kind, e.detail) for e in rec.stream("hil/local/events")]


def session_t(rec, wall_ns: int) -> float:
    return (wall_ns - rec.stream("hil/local/runner/start").messages[0].t0_ns) / 1e9


def longest_pause_s(rec, stream: str = "plant/state") -> float:
    return float(np.max(np.diff(rec.stream(f"hil/local/{stream}").log_time_ns)) / 1e9)


def check_paused_equals_undisturbed(run: Run, rec, undisturbed: Path) -> str:
    assert run.code == 0, run.said
    counts = gapless(rec)
    pause_s = longest_pause_s(rec)
    assert pause_s > 0.9 * STOP_S, f"the stop fell outside the run: longest pause {pause_s:.2f} s"
    for stream in DATA_FIELDS:
        a, sim = fields(run.out, stream), fields(undisturbed, stream)
        for name in a:
            if name == "header.seq" or stream == "plant/measurement" and name == "arm_state":
                continue
            assert np.array_equal(a[name], sim[name]), f"{stream}.{name} differs from the undisturbed hil sim"
    return f"paused {pause_s:.2f} s; {counts['plant/state']} plant states, equal to hil sim"


def _row_outcome(row, run: Run, rec, undisturbed: Path | None) -> str:  # noqa: C901 (one branch per row, on purpose)
    said, ev = run.said, events_of(rec) if rec is not None else []
    exit_s = (run.ended_ns - run.fault_ns) / 1e9
    if row.fault == "kill -9":
        assert run.code == 1 and f"{row.service} exited with -9" in said, said
    if row.id in ("real-time-router-kill", "lockstep-router-kill"):
        assert "router exited with -9: the session's transport is gone" in said, said
        assert not rec.truncated
        counts = gapless(rec)
        return f"exit 1 {exit_s:.1f} s after the kill; file closed with {counts['plant/state']} plant states"
    if row.id == "real-time-router-stop":
        stale = [d for _t, src, k, d in ev if src == "plant" and k == "stale_command"]
        assert stale, ev
        age = float(re.search(r"is ([0-9.]+) s old", stale[0]).group(1))
        assert 3 * DT < age <= 4 * DT + 1e-9, stale[0]
        runs = [v for v, _a, _b in segments(list(rec.stream("hil/local/plant/state")["arm_state"]))]
        assert runs[:4] == ["DISARMED", "ARMED", "SAFE", "ARMED"], runs
        assert "hil run: went SAFE" in said, said
        not_armed_is_still(rec.stream("hil/local/plant/state"))
        counts = gapless(rec)
        return f"SAFE {age * 1e3:.0f} ms after the last command; re-armed; {counts['plant/state']} plant states, none lost"
    if row.id == "real-time-recorder-stop":
        assert run.code == 0, said
        counts = gapless(rec)
        assert counts["plant/state"] == round(RT_DURATION_S / DT)
        assert not unexplained_safe(rec), unexplained_safe(rec)
        return f"all {counts['plant/state']} plant states; longest pause in log time {longest_pause_s(rec):.2f} s"
    if row.id == "real-time-platform-stop":
        assert run.code == 0, said
        held = [d for _t, src, k, d in ev if src == "plant" and "held for" in d]
        assert held, ev
        periods = int(re.search(r"held for (\d+) periods", held[0]).group(1))
        assert periods >= 0.9 * STOP_S / DT, held[0]
        assert not unexplained_safe(rec), unexplained_safe(rec)
        counts = gapless(rec)
        return f"held the last platform state {periods} periods; {counts['plant/state']} plant states, none lost"
    if row.id == "real-time-plant-stop":
        stalls = [d for _t, src, k, d in ev if src == "plant" and k == "deadline_missed" and "stalled" in d]
        assert stalls, ev
        late_s = float(re.search(r"began ([0-9.]+) s late", stalls[0]).group(1))
        periods = int(re.search(r"(\d+) periods ran late", stalls[0]).group(1))
        assert late_s > 0.9 * STOP_S and periods >= 0.9 * STOP_S / DT, stalls[0]
        missed = float(re.search(r"([0-9.]+) % of deadlines missed", said).group(1))
        assert missed >= 100 * 0.9 * periods / (RT_DURATION_S / DT), said
        assert not unexplained_safe(rec), unexplained_safe(rec)
        counts = gapless(rec)
        return (f"began {late_s:.2f} s late, {periods} periods late; verdict {missed:.1f} % missed; "
                f"{counts['plant/state']} plant states, none lost")
    if row.id in ("real-time-recorder-kill", "lockstep-recorder-kill"):
        assert "recording failed: recorder exited with -9" in said and "ending the session in order" in said, said
        if row.mode == RT:
            assert "platform: ramp to neutral from t =" in said and "platform at neutral" in said, said
        else:
            assert "no ramp" in said, said
        assert re.search(r"adapter disarmed: .* from ARMED", said), said  # DISARMED from ARMED: never SAFE
        assert rec.truncated and len(rec.stream("hil/local/plant/state")) > 100
        return f"torn file with {len(rec.stream('hil/local/plant/state'))} plant states; exit {exit_s:.1f} s after"
    if row.id == "lockstep-platform-kill":
        assert ("plant", "lockstep_timeout") in {(src, k) for _t, src, k, _d in ev}, ev
        safe = [d for _t, src, k, d in ev if src == "plant" and k == "safe_entered"]
        assert safe and "platform" in safe[0], ev
        ticks = [(t.phase, t.detail) for t in rec.stream("hil/local/lockstep/tick")]
        assert ticks[-1][0] == "aborted" and "platform" in ticks[-1][1], ticks[-1]
        return f"SAFE at tick {len(rec.stream('hil/local/plant/state')) - 1}; exit {exit_s:.1f} s after the kill"
    if row.id == "lockstep-plant-kill":
        assert "lockstep timeout alarm" not in said, said  # ended at the exit, not by the others' timeouts
        assert not rec.truncated
        seq = list(rec.stream("hil/local/plant/state")["header.seq"])
        assert seq == list(range(len(seq)))
        return f"exit {exit_s:.1f} s after the kill; {len(seq)} plant states, seq-gapless"
    if row.mode == LS and row.fault == "SIGSTOP 2 s":
        return check_paused_equals_undisturbed(run, rec, undisturbed)
    raise AssertionError(f"{row.id}: no check written for this row")


@pytest.mark.slow
@pytest.mark.parametrize("row", matrix_rows(), ids=lambda row: row.id)
def test_fault(row, tmp_path, free_port, request):
    undisturbed = request.getfixturevalue("undisturbed") if row.mode == LS else None  # only lockstep compares
    run = Run(row.mode, free_port(), tmp_path / "fault.mcap", RT_LONGER_S.get(row.id))
    try:
        run.fault(row.service, row.fault)
        if row.id == "real-time-router-stop":  # the operator re-arms once the router runs again
            run.proc.wait_line(r"^progress t=", 10)
            rearm(run.proc)
        run.finish()
    finally:
        run.release()
    rec = open_recording(run.out)
    measured = _row_outcome(row, run, rec, undisturbed)
    results = os.environ.get("HIL_FAULT_RESULTS")
    if results:
        Path(results).mkdir(parents=True, exist_ok=True)
        (Path(results) / f"{row.id}.json").write_text(json.dumps({"row": row.id, "measured": measured}))


def _manifest(tmp_path: Path, endpoint: str, time_mode: str, duration_s: float) -> Path:
    """One host ("h1", on loopback) running all four services under one agent."""
    path = tmp_path / "up.toml"
    path.write_text(f'[session]\nname = "fx"\nscenario = "paper-c"\ntime_mode = "{time_mode}"\n'
                    f'set = ["duration_s={duration_s}"]\nlease_ms = 1000\n'
                    f'[operator]\nconnect = ["{endpoint}"]\n[routers.lab]\nhost = "h1"\nlisten = ["{endpoint}"]\n'
                    f'[hosts.h1]\nconnect = ["{endpoint}"]\nservices = ["recorder", "platform", "plant", "controller"]\n'
                    f'[services.recorder]\nout = "{tmp_path / "fx.mcap"}"\n')
    return path


@pytest.mark.slow
def test_agent_killed_mid_session(tmp_path, free_port):
    """kill -9 of the agent: the loop runs on to its end (no agent is on its path); `hil up` says the agent is
    gone at once, and fails at the end because nobody can stop the services (they run on, orphaned)."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    procs, service_pids = [], []
    try:
        router = LineProcess([sys.executable, "-m", "hil.transport.router", "--listen", endpoint, "--lease-ms", "1000",
                              "--site", "lab"])
        procs.append(router)
        router.wait_line(r"^ready ", 30)
        agent = LineProcess([sys.executable, "-m", "hil.cli.main", "agent", "--host", "h1", "--connect", endpoint,
                             "--log-dir", str(tmp_path / "agent")])
        procs.append(agent)
        agent.wait_line(r"^ready agent ", 30)
        up = HilProcess("up", str(_manifest(tmp_path, endpoint, LS, LS_DURATION_S)))
        procs.append(up)
        while len(service_pids) < 4:
            service_pids.append(int(up.wait_line(r"^started \w+ on h1 pid=(\d+)", 90).group(1)))
        up.wait_line(r"^running \d+ ticks", 60)
        os.kill(agent.process.pid, signal.SIGKILL)
        up.wait_line(r"^agent of host h1 gone: its services run on unsupervised", 10)
        up.wait_line(rf"^finished: {round(LS_DURATION_S / DT)}/{round(LS_DURATION_S / DT)} ticks", 60)
        assert up.finish(90) == 1
        said = "".join(up.stdout) + up.stderr
        for service in ("recorder", "platform", "plant", "controller"):
            assert f"FAILED: {service} on host h1 not stopped: its agent did not answer" in said, said
        for pid in service_pids:
            os.kill(pid, 0)  # still running: nobody could stop them (so the test does, below)
    finally:
        for pid in service_pids:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        for proc in reversed(procs):
            if proc.process.poll() is None:
                proc.process.kill()
                proc.process.wait(10)
    rec = open_recording(tmp_path / "fx.mcap")  # torn (its recorder never stopped), read up to its last flush
    states = rec.stream("hil/fx/plant/state")
    assert rec.truncated and set(states["arm_state"]) == {"ARMED"} and len(states) > 100
