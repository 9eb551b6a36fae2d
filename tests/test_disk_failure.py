"""A full, failing or vanished disk: the file keeps what was written and reads back up to the failure, the
recorder says so, and a session ends in order (adapter DISARMED, not SAFE) with a non-zero exit.

The full disk is a small tmpfs mounted by the test (root only, as CI runs)."""
from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import uuid

import pytest

from hil.messages import PlantState, make_header
from hil.recording import McapRecorder, open_recording
from test_recording import FakeClock

TOPIC = "hil/local/plant/state"
pytestmark = pytest.mark.skipif(os.geteuid() != 0, reason="mounting a small tmpfs needs root")


@contextlib.contextmanager
def small_disk(tmp_path, size_kib: int):
    where = tmp_path / f"disk-{uuid.uuid4().hex[:6]}"
    where.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_kib}k", "tmpfs", str(where)], check=True)
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


def state(i: int) -> bytes:
    return PlantState(header=make_header(i * 0.005, i, "b", 1_000 + i), q=[i * 1e-3] * 4, qd=[0.1] * 4,
                      tool_local=[1.0, 2.0], u_applied=[0.0] * 3).SerializeToString()


def test_a_full_disk_ends_the_file_at_its_last_whole_chunk_and_loses_nothing_written(tmp_path):
    with small_disk(tmp_path, 256) as disk:
        path = disk / "full.mcap"
        clock = FakeClock()
        rec = McapRecorder(path, clock=clock, compression="none", validate_payloads=False)
        rec.add_channel(TOPIC, PlantState)
        flushed = 0  # messages written before the last flush that succeeded
        written = 0
        for i in range(100_000):
            if not rec.write(TOPIC, state(i), 1_000 + i, 1_000 + i, i):
                break
            written += 1
            if i % 50 == 49:
                clock.now += 1.0
                rec.maybe_flush()
                if rec.stats.failure:
                    break
                flushed = written
        stats = rec.close()
        assert stats.failure.startswith("ENOSPC"), stats
        back = open_recording(path)
        assert back.truncated and not back.damaged, back.damage_lines()
        got = [m.header.seq for m in back.stream(TOPIC)]
        assert got == list(range(len(got))) and len(got) >= flushed > 0  # every flushed message, in order
        assert rec.write(TOPIC, state(0), 1, 1, 0) is False  # nothing more goes to a failed file


def test_a_removed_file_is_a_failure_not_a_silent_write_into_nowhere(tmp_path):
    clock = FakeClock()
    path = tmp_path / "gone.mcap"
    rec = McapRecorder(path, clock=clock, validate_payloads=False)
    rec.add_channel(TOPIC, PlantState)
    rec.write(TOPIC, state(0), 1, 1, 0)
    clock.now += 2.0
    rec.maybe_flush()
    assert not rec.stats.failure
    path.unlink()
    rec.write(TOPIC, state(1), 2, 2, 1)
    clock.now += 2.0
    rec.maybe_flush()
    assert "removed or replaced" in rec.stats.failure
    rec.close()


def test_a_session_whose_disk_fills_ends_in_order_and_exits_non_zero(tmp_path):
    with small_disk(tmp_path, 320) as disk:
        out = disk / "session.mcap"
        run = subprocess.run([sys.executable, "-m", "hil.cli.main", "run", "paper-c", "--set", "duration_s=30",
                              "--out", str(out)], capture_output=True, text=True, timeout=300)
        said = run.stdout + run.stderr
        assert run.returncode == 1, said
        assert "recording failed: " in said and "ENOSPC" in said and "ending the session" in said, said
        assert "disarm: " in said, said  # the adapter was disarmed (not SAFE) before the services stopped
        assert "Traceback" not in said
        back = open_recording(out)
        assert back.truncated and not back.damaged, back.damage_lines()
        seqs = list(back.stream(TOPIC)["header.seq"])
        assert seqs and seqs == list(range(len(seqs)))  # what was written reads back, without a hole
