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
from fault_matrix import (
    LOCKSTEP_TICK_TIMEOUT_S,
    LS,
    RT,
    STOP_S,
    by_id,
    in_suite,
    markdown,
    matrix_rows,
)
from hil_process import ROOT, HilProcess, LineProcess, hil_in_process
from test_realtime_support import (
    Session,
    not_armed_is_still,
    segments,
    take_turn,
    unexplained_safe,
)
from test_services_lockstep import DATA_FIELDS, fields, run_hil, same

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


def rearm_with(arm_once, timeout_s: float = 15.0) -> None:
    """The operator's `hil arm`, again while the router is still catching up (its clients reconnecting)."""
    deadline = time.monotonic() + timeout_s
    while True:
        arm = arm_once()
        if arm.returncode == 0 and "armed" in arm.stdout:
            return
        assert time.monotonic() < deadline, arm.stdout + arm.stderr


def wait_running(proc: LineProcess, started: str, until_t_s: float) -> dict[str, int]:
    """The four services' pids (from `started` lines), once the run is under way past session time until_t_s."""
    pids = {}
    while len(pids) < 4:
        m = proc.wait_line(started, 90)
        pids[m.group(1)] = int(m.group(2))
    proc.wait_line(r"^running \d+ ticks", 60)
    while float(proc.wait_line(r"^progress t=([0-9.]+)", 30).group(1)) < until_t_s:
        pass
    return pids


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
        self.pids |= wait_running(self.proc, r"^started (\w+) pid=(\d+)", 1.5)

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
    """Each recorded stream's samples, asserting its seqs run without a hole or a repeat from its first; nothing
    stated lost. The set, not the file's order: a sample recovered from its publisher's cache is written when it
    arrives, after newer ones (seen under load: controller/command after a router stop)."""
    counts = {}
    for stream in RECORDED:
        seq = np.sort(np.asarray(rec.stream(f"hil/{session}/{stream}")["header.seq"], dtype=np.int64))
        assert len(seq), f"{stream}: no samples"
        expected = np.arange(seq[0], seq[0] + len(seq))
        missing = np.setdiff1d(np.arange(seq[0], seq[-1] + 1), seq)
        assert np.array_equal(seq, expected), f"{stream}: seq holes {missing[:10]}, repeats {len(seq) - len(np.unique(seq))}"
        counts[stream] = len(seq)
    assert not rec.losses, rec.damage_lines()
    loss = json.loads(rec.metadata["hil.sync"]["loss"])
    assert loss["lost_samples"] == 0 and not loss["gaps"], loss
    return counts


def events_of(rec) -> list[tuple[float, str, str, str]]:
    return [(e.header.t, e.source, e.kind, e.detail) for e in rec.stream("hil/local/events")]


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
            assert same(a[name], sim[name]), f"{stream}.{name} differs from the undisturbed hil sim"
    return f"paused {pause_s:.2f} s; {counts['plant/state']} plant states, equal to hil sim"


def _row_outcome(row, run: Run, rec, undisturbed: Path | None) -> str:  # one branch per row, on purpose
    said, ev = run.said, events_of(rec) if rec is not None else []
    exit_s = (run.ended_ns - run.fault_ns) / 1e9
    if row.fault == "kill -9":
        assert run.code == 1 and f"{row.service} exited with -9" in said, said
    if row.id in ("real-time-router-kill", "lockstep-router-kill"):
        assert "router exited with -9: the session's transport is gone" in said, said
        assert not rec.truncated
        counts = gapless(rec)
        return f"exit 1 {exit_s:.1f} s after the kill; file closed with {counts['plant/state']} plant states"
    if row.id in ("real-time-router-stop", "real-time-platform-stop"):  # the platform's states stop either way
        assert run.code == 0, said
        held = [d for _t, src, k, d in ev if src == "plant" and "held for" in d]
        assert held, ev
        periods = int(re.search(r"held for (\d+) periods", held[0]).group(1))
        assert periods >= 0.9 * STOP_S / DT, held[0]
        assert not unexplained_safe(rec), unexplained_safe(rec)
        counts = gapless(rec)
        return f"held the last platform state {periods} periods; {counts['plant/state']} plant states, none lost"
    if row.id == "real-time-recorder-stop":
        assert run.code == 0, said
        counts = gapless(rec)
        assert counts["plant/state"] == round(RT_DURATION_S / DT)
        assert not unexplained_safe(rec), unexplained_safe(rec)  # a stall of the host explains a SAFE, no other
        return f"all {counts['plant/state']} plant states; longest pause in log time {longest_pause_s(rec):.2f} s"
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
@pytest.mark.parametrize("row", [pytest.param(row, id=row.id, marks=() if in_suite(row) else pytest.mark.matrix)
                                 for row in matrix_rows()])
def test_fault(row, tmp_path, free_port, request):
    undisturbed = request.getfixturevalue("undisturbed") if row.mode == LS else None  # only lockstep compares
    run = Run(row.mode, free_port(), tmp_path / "fault.mcap", RT_LONGER_S.get(row.id))
    try:
        run.fault(row.service, row.fault)
        run.finish()
    finally:
        run.release()
    rec = open_recording(run.out)
    measured = _row_outcome(row, run, rec, undisturbed)
    results = os.environ.get("HIL_FAULT_RESULTS")
    if results:
        Path(results).mkdir(parents=True, exist_ok=True)
        (Path(results) / f"{row.id}.json").write_text(json.dumps({"row": row.id, "measured": measured}))


def _manifest(tmp_path: Path, endpoint: str, time_mode: str, duration_s: float, sets: tuple[str, ...] = ()) -> Path:
    """One host ("h1", on loopback) running all four services under one agent; the controller and the
    recorder restarted on failure (the actuators never are, whatever a manifest asks)."""
    path = tmp_path / "up.toml"
    restart = 'restart = "on-failure"\nmax_restarts = 2\n'
    path.write_text(f'[session]\nname = "fx"\nscenario = "paper-c"\ntime_mode = "{time_mode}"\n'
                    f'set = {json.dumps([f"duration_s={duration_s}", *sets])}\nlease_ms = 1000\n'
                    f'[operator]\nconnect = ["{endpoint}"]\n[routers.lab]\nhost = "h1"\nlisten = ["{endpoint}"]\n'
                    f'[hosts.h1]\nconnect = ["{endpoint}"]\nservices = ["recorder", "platform", "plant", "controller"]\n'
                    f'[services.recorder]\nout = "{tmp_path / "fx.mcap"}"\n{restart}[services.controller]\n{restart}')
    return path


class Up:
    """A router and an agent on loopback, `hil up` of a one-host manifest; the service pids it printed."""

    def __init__(self, tmp_path: Path, port: int, mode: str, duration_s: float, sets: tuple[str, ...] = ()):
        self.endpoint = f"tcp/127.0.0.1:{port}"
        self.tmp, self.procs = tmp_path, []
        self._lock = take_turn() if mode == RT else None  # real-time sessions of parallel workers take turns
        self.router = self.start([sys.executable, "-m", "hil.transport.router", "--listen", self.endpoint,
                                  "--lease-ms", "1000", "--site", "lab"], r"^ready ")
        self.agent = self.start([sys.executable, "-m", "hil.cli.main", "agent", "--host", "h1", "--connect",
                                 self.endpoint, "--log-dir", str(tmp_path / "agent")], r"^ready agent ")
        self.up = self.start([sys.executable, "-m", "hil.cli.main", "up",
                              str(_manifest(tmp_path, self.endpoint, mode, duration_s, sets))])
        self.pids = wait_running(self.up, r"^started (\w+) on h1 pid=(\d+)", 1.0)

    def start(self, argv: list[str], ready: str | None = None) -> LineProcess:
        proc = LineProcess(argv)
        self.procs.append(proc)
        if ready:
            proc.wait_line(ready, 30)
        return proc

    def restart(self, proc: LineProcess, ready: str) -> LineProcess:
        """kill -9 and the same command again (what systemd's Restart= does for the router and the agent)."""
        proc.process.kill()
        proc.process.wait(10)
        return self.start(proc.argv, ready)

    def arm(self) -> None:
        rearm_with(lambda: hil_in_process("arm", "--connect", self.endpoint, "--session", "fx"))

    def finish(self) -> tuple[int, str]:
        code = self.up.finish(120)
        return code, "".join(self.up.stdout) + self.up.stderr

    def close(self) -> None:
        for pid in self.pids.values():  # whatever no agent stopped (the rows where the agent was lost)
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        for proc in reversed(self.procs):
            if proc.process.poll() is None:
                proc.process.kill()
                proc.process.wait(10)
        if self._lock is not None:
            self._lock.close()


UP_DURATION_S = {"real-time-controller-restart": 15.0}  # a new controller process: seconds to start on a busy host
UP_CASES = ("lockstep-agent-kill", "real-time-agent-kill", "real-time-agent-stop", "lockstep-agent-stop",
            "real-time-controller-restart", "lockstep-controller-restart", "real-time-recorder-restart",
            "real-time-router-restart", "real-time-agent-restart", "lockstep-router-restart",
            "lockstep-recorder-restart", "lockstep-agent-restart")


@pytest.mark.slow
@pytest.mark.matrix  # ~3 min of agents and restarts: ./dev faults runs them, ./dev test leaves them out
@pytest.mark.parametrize("case", UP_CASES)
def test_up_fault(case, tmp_path, free_port):
    """Faults of what `hil up` stands on (its agent, its router) and restarts by an agent's policy."""
    mode, service, fault = case.split("-", 2) if case.startswith("lockstep") else ("real-time", *case[10:].split("-"))
    # Deadline misses are measured in benchmarks, not judged here; a SAFE is judged where the fault causes one.
    sets = ("session.max_missed_fraction=1.0",) + (("session.fail_on_unplanned_safe=false",) if fault == "stop" else ())
    duration_s = UP_DURATION_S.get(case, RT_DURATION_S if mode == RT else 20.0)
    up = Up(tmp_path, free_port(), mode, duration_s, sets)
    try:
        victim = {"agent": up.agent, "router": up.router}.get(service)
        pid = victim.process.pid if victim is not None else up.pids[service]
        if fault == "stop":
            os.kill(pid, signal.SIGSTOP)
            try:
                threading.Event().wait(STOP_S)  # the fault's length, not a wait for anything
            finally:
                os.kill(pid, signal.SIGCONT)
        elif fault == "restart" and victim is not None:
            up.restart(victim, r"^ready ")
        else:  # kill -9; for the controller and the recorder the agent's policy restarts it
            os.kill(pid, signal.SIGKILL)
        if case in ("real-time-controller-restart", "real-time-router-restart"):
            up.up.wait_line(r"^controller ready again", 30)
            up.arm()
        code, said = up.finish()
    finally:
        up.close()
    assert code == (0 if fault == "stop" or case.endswith("agent-restart") else 1), said
    rec = open_recording(tmp_path / "fx.mcap")
    states = rec.stream("hil/fx/plant/state")
    runs = [v for v, _a, _b in segments(list(states["arm_state"]))]
    not_armed_is_still(states)
    if service == "agent":
        assert "agent of host h1 gone (the agent, or its link): its services run on unsupervised" in said, said
    if service == "agent" and fault == "kill":
        for name in ("recorder", "platform", "plant", "controller"):
            assert f"FAILED: {name} on host h1 not stopped: its agent did not answer" in said, said
        assert rec.truncated and len(states) > 100  # the loop ran on; nobody closed the file
        assert "SAFE" not in runs if mode == LS else not unexplained_safe(rec, "fx"), runs  # RT: a stall may
    elif service == "agent" and fault == "restart":  # the new agent adopts the services and stops them at the end
        assert "agent of host h1 back" in said and "not stopped" not in said, said
        for name in ("recorder", "platform", "plant", "controller"):
            assert re.search(rf"^{name} adopted by the new agent of h1 pid={up.pids[name]} ", said, re.M), said
            assert f"stopped {name} on h1 (adopted: exit code unknown)" in said, said
        assert not rec.truncated and len(states) > 100, len(states)  # closed by the recorder's own SIGTERM path
        assert "SAFE" not in runs if mode == LS else not unexplained_safe(rec, "fx"), runs
    elif service == "agent":  # stopped 2 s: gone, back, and it stops its services at the end
        assert "agent of host h1 back" in said and "not stopped" not in said, said
        assert not rec.truncated and ("SAFE" not in runs if mode == LS else not unexplained_safe(rec, "fx")), runs
    elif case == "real-time-controller-restart":
        assert re.search(r"controller on h1 exited with -9; restarting", said), said
        assert runs[:4] == ["DISARMED", "ARMED", "SAFE", "ARMED"], runs  # SAFE until the operator's arm
        assert "hil up: FAILED: SAFE at t" in said, said
    elif case == "lockstep-controller-restart":  # the run ends at the tick, before the agent's restart matters
        assert re.search(r"run aborted at tick \d+: liveliness_lost: controller gone", said) and runs[-1] == "SAFE", said
    elif case == "lockstep-router-restart":  # every token goes with the router; the tick in flight is lost
        assert said.count("ready again") >= 4 and "SAFE" in runs, said
        assert "lockstep timeout alarm from" in said, said
    elif case == "lockstep-recorder-restart":
        assert "FAILED: the recording is split: the recorder was restarted 1 time(s)" in said, said
        assert rec.truncated and "SAFE" not in runs
        gapless(open_recording(tmp_path / "fx.restart1.mcap"), "fx")
    elif case == "real-time-recorder-restart":
        assert "FAILED: the recording is split: the recorder was restarted 1 time(s)" in said, said
        assert rec.truncated and not unexplained_safe(rec, "fx")
        second = open_recording(tmp_path / "fx.restart1.mcap")
        later = np.asarray(second.stream("hil/fx/plant/state")["header.seq"])
        # The new file starts with what the publishers' caches still held (measured: from seq 0 to 2.7 s after
        # the first file's end), then runs gapless to the session's end; the gap between the files is the
        # loss the FAILED line states.
        gapless(second, "fx")
        assert len(later) and later[-1] == round(RT_DURATION_S / DT) - 1, (later[0], later[-1])
    elif case == "real-time-router-restart":
        assert said.count("ready again") >= 4 and runs[:4] == ["DISARMED", "ARMED", "SAFE", "ARMED"], said
        assert "hil up: FAILED: SAFE at t" in said, said
        gapless(rec, "fx")
    else:
        raise AssertionError(f"{case}: no check written")
