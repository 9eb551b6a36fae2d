"""One real-time session per host (hil.session.rt_lease): taken, refused with who holds it, waited for,
freed by a holder's death; `hil run` refuses in one line."""
from __future__ import annotations

import os
import select
import signal
import subprocess
import sys

import pytest

from hil.session.rt_lease import LEASE_FILE_ENV, WAIT_ENV, HostBusy, RealTimeLease, default_wait_s, read_holder

HOLDER = """
import sys
from pathlib import Path
from hil.session.rt_lease import RealTimeLease
lease = RealTimeLease("other-session", Path(sys.argv[1])).acquire()
print("held", flush=True)
sys.stdin.read()  # until the test closes our stdin
lease.release()
"""


def start_holder(path):
    proc = subprocess.Popen([sys.executable, "-c", HOLDER, str(path)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            text=True)
    ready, _, _ = select.select([proc.stdout], [], [], 60)
    assert ready and proc.stdout.readline().strip() == "held", "the holder process did not take the lease"
    return proc


def test_a_second_session_is_refused_naming_the_holder_then_takes_the_lease_once_it_is_free(tmp_path):
    path = tmp_path / "rt.lock"
    holder = start_holder(path)
    try:
        with pytest.raises(HostBusy) as refused:
            RealTimeLease("mine", path).acquire(0.0)
        text = str(refused.value)
        assert f"pid {holder.pid}" in text and "'other-session'" in text and str(path) in text
        assert "--rt-wait-s" in text and "\n" not in text
        assert read_holder(path).pid == holder.pid
    finally:
        holder.stdin.close()
        holder.wait(30)
    with RealTimeLease("mine", path).acquire(0.0) as lease:
        assert lease.held and read_holder(path).session == "mine" and read_holder(path).pid == os.getpid()
    assert not lease.held and read_holder(path) is None  # released: the file no longer names anyone


def test_a_killed_holder_leaves_no_stale_lease(tmp_path):
    path = tmp_path / "rt.lock"
    holder = start_holder(path)
    os.kill(holder.pid, signal.SIGKILL)
    holder.wait(30)
    assert read_holder(path).pid == holder.pid  # its note is still there, its lock is not
    RealTimeLease("mine", path).acquire(0.0).release()


def test_waiting_takes_the_lease_when_the_holder_ends_and_says_so_once(tmp_path):
    path = tmp_path / "rt.lock"
    first = RealTimeLease("first", path).acquire()
    said, naps = [], []

    def nap(seconds):  # the holder ends during the second nap
        naps.append(seconds)
        if len(naps) == 2:
            first.release()

    second = RealTimeLease("second", path).acquire(30.0, said.append, nap=nap)
    assert second.held and len(naps) == 2 and all(0 < s <= 0.1 for s in naps)
    assert len(said) == 1 and "waiting up to 30 s" in said[0] and "'first'" in said[0]
    second.release()


def test_a_wait_that_runs_out_says_how_long_it_waited(tmp_path):
    path = tmp_path / "rt.lock"
    now = [0.0]
    with RealTimeLease("first", path).acquire():
        with pytest.raises(HostBusy, match=r"still runs on this host after 2 s of waiting .*'first'"):
            RealTimeLease("second", path).acquire(2.0, clock=lambda: now[0], nap=lambda s: now.__setitem__(0, now[0] + s))
    assert now[0] == pytest.approx(2.0)


@pytest.mark.parametrize("text", ["abc", "-1", "nan"])
def test_a_bad_wait_from_the_environment_is_named(monkeypatch, text):
    monkeypatch.setenv(WAIT_ENV, text)
    with pytest.raises(ValueError, match=WAIT_ENV):
        default_wait_s()


def test_hil_run_refuses_in_one_line_while_another_real_time_session_holds_the_host(tmp_path):
    path = tmp_path / "rt.lock"
    env = {**os.environ, LEASE_FILE_ENV: str(path), WAIT_ENV: "0"}
    with RealTimeLease("someone-elses", path).acquire():
        r = subprocess.run([sys.executable, "-m", "hil.cli.main", "run", "paper-c", "--mode", "real-time",
                            "--rt-priority", "--out", str(tmp_path / "x.mcap"), "--set", "duration_s=1"],
                           capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hil: error: another real-time session runs on this host")
    assert "'someone-elses'" in lines[0] and "Traceback" not in r.stderr
    assert not (tmp_path / "x.mcap").exists()  # nothing started
