"""`hil run` leaves nothing behind: no process, no bound port, no shared memory, no temporary file,
whether the session is interrupted (SIGINT, SIGTERM) or fails (a service killed by no plan)."""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import psutil
import pytest

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[1]


def shm() -> set[str]:
    try:
        return set(os.listdir("/dev/shm"))
    except FileNotFoundError:
        return set()


def mapped_shm() -> set[str]:
    """Segments of /dev/shm some live process maps (other tests' sessions run in parallel)."""
    held = set()
    for maps in Path("/proc").glob("[0-9]*/maps"):
        try:
            text = maps.read_text()
        except OSError:
            continue
        held.update(line.rsplit("/dev/shm/", 1)[1].split()[0] for line in text.splitlines() if "/dev/shm/" in line)
    return held


def orphaned_shm(before: set[str]) -> set[str]:
    """Segments that appeared during the run and that no live process maps: left behind."""
    return (shm() - before) - mapped_shm()


def port_is_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def gone(pid: int) -> bool:
    try:
        return psutil.Process(pid).status() == psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return True


def run_until(tmp_path, free_port, trigger: str, act) -> tuple[int, str, dict[str, int], int]:
    """A lockstep `hil run` whose stdout is read until a line starts with `trigger`, then act(runner, pids). 60 s of
    session: far past the trigger (each service checks the whole duration against the envelope before it is
    ready: 600 s cost ~6 s of start-up)."""
    port = free_port()
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = dict(os.environ, TMPDIR=str(tmp))  # every temporary file the run makes, in one place to check
    runner = subprocess.Popen([sys.executable, "-m", "hil.cli.main", "run", "paper-c", "--set", "duration_s=60",
                               "--listen", f"tcp/127.0.0.1:{port}", "--out", str(tmp_path / "run.mcap")],
                              cwd=ROOT, env=env, text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    pids: dict[str, int] = {}
    lines = []
    for line in runner.stdout:
        lines.append(line)
        if line.startswith("started ") and " pid=" in line:
            name, pid = line.split()[1], int(line.split("pid=")[1].split()[0])
            pids[name] = pid
        if line.startswith(trigger):
            act(runner, pids)
            break
    # The runner's stop may take each service's stop timeout in turn and the router's (10 s each, 50 s in all).
    try:
        out, err = runner.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        runner.kill()
        out, err = runner.communicate()
        raise AssertionError(f"the runner did not end within 120 s of {trigger!r}:\n{''.join(lines)}{out}{err}")
    return runner.returncode, "".join(lines) + out + err, pids, port


def assert_nothing_left(pids: dict[str, int], port: int, tmp: Path, shm_before: set[str], said: str) -> None:
    assert set(pids) >= {"recorder", "platform", "controller", "plant"}, said
    left = {name: pid for name, pid in pids.items() if not gone(pid)}
    assert not left, f"processes left behind: {left}\n{said}"
    assert port_is_free(port), f"the router's port {port} is still bound\n{said}"
    assert not orphaned_shm(shm_before), f"shared memory left behind: {orphaned_shm(shm_before)}"
    assert not list(tmp.iterdir()), f"temporary files left behind: {list(tmp.iterdir())}"
    assert "Traceback" not in said


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_session_stops_everything_it_started(tmp_path, free_port, signum):
    before = shm()
    code, said, pids, port = run_until(tmp_path, free_port, "running ", lambda r, _p: r.send_signal(signum))
    assert code != 0, said
    assert_nothing_left(pids, port, tmp_path / "tmp", before, said)


def test_a_failing_session_stops_everything_it_started_and_says_why(tmp_path, free_port):
    before = shm()
    code, said, pids, port = run_until(tmp_path, free_port, "running ",
                                       lambda _r, p: os.kill(p["controller"], signal.SIGKILL))
    assert code == 1, said
    assert "hil run: FAILED: " in said and "controller" in said, said
    assert_nothing_left(pids, port, tmp_path / "tmp", before, said)


def test_hil_sims_writer_process_does_not_outlive_a_killed_sim(tmp_path):
    """The MCAP writer of `hil sim` is a child process: a SIGKILLed sim (a timeout) must not leave it behind."""
    sim = subprocess.Popen([sys.executable, "-m", "hil.cli.main", "sim", "paper-c", "--set", "duration_s=600",
                            "--out", str(tmp_path / "sim.mcap")], cwd=ROOT, text=True,
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    parent = psutil.Process(sim.pid)
    writer = None
    for line in sim.stderr:  # the progress bar: the writer runs once periods are being played
        writer = next(iter(parent.children()), None)
        if writer is not None:
            break
    assert writer is not None, "no writer process seen"
    sim.kill()
    sim.wait(30)
    try:
        writer.wait(30)  # psutil: returns once it is gone, raises TimeoutExpired if it stays
    except psutil.TimeoutExpired:
        writer.kill()  # the test's own mess, not the next test's
        raise AssertionError("the writer process outlived the killed sim by 30 s") from None
