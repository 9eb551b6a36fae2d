"""A full, failing or vanished disk: the file keeps what was written and reads back up to the failure, the
recorder says so, and a session ends in order with a non-zero exit: in real time the platform ramps to
neutral with the adapter still armed, then the adapter is DISARMED (never SAFE); in lockstep it is
disarmed at the current tick.

The full disk is a small tmpfs mounted by the test (root only, as CI runs). What happens after the failure
is not in the file, so the real-time test watches it live, through a client of the session's router."""
from __future__ import annotations

import contextlib
import itertools
import os
import subprocess
import sys
import uuid

import pytest
import zenoh
from test_realtime_support import (
    SESSION,
    sessions,  # noqa: F401  (fixture)
)
from test_recording import FakeClock

from hil.messages import PlantState, PlatformState, make_header
from hil.recording import McapRecorder, open_recording
from hil.transport.config import ZenohEndpoints, make_zenoh_config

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
        assert "recording failed: " in said and "ENOSPC" in said and "ending the session in order" in said, said
        assert "disarming at the current tick, no ramp" in said, said  # lockstep: nothing physical to ramp
        assert "disarm: " in said and "adapter disarmed: operator disarm from ARMED" in said, said  # not SAFE
        assert "safe_entered" not in said and "Traceback" not in said, said
        back = open_recording(out)
        assert back.truncated and not back.damaged, back.damage_lines()
        seqs = list(back.stream(TOPIC)["header.seq"])
        assert seqs and seqs == list(range(len(seqs)))  # what was written reads back, without a hole


class LiveStates:
    """What the session publishes after the recording failed (so not in the file), from a client of its router:
    plant/state as (session time, heave the plant feels, arm state) and the generator's own platform/state as
    (session time, heave commanded)."""

    def __init__(self, endpoint: str):
        self.session = zenoh.open(make_zenoh_config(ZenohEndpoints(mode="client", connect=(endpoint,))))
        self.plant: list[tuple[float, float, str]] = []
        self.platform: list[tuple[float, float]] = []
        self._subs = [self.session.declare_subscriber(f"hil/{SESSION}/plant/state", self._on_plant),
                      self.session.declare_subscriber(f"hil/{SESSION}/platform/state", self._on_platform)]

    def _on_plant(self, sample) -> None:
        st = PlantState.FromString(sample.payload.to_bytes())
        self.plant.append((st.header.t, st.heave, st.arm_state))

    def _on_platform(self, sample) -> None:
        st = PlatformState.FromString(sample.payload.to_bytes())
        self.platform.append((st.header.t, st.heave))

    def close(self) -> None:
        del self._subs
        self.session.close()


def test_a_real_time_session_whose_disk_fills_ramps_the_platform_to_neutral_armed_then_disarms(
        tmp_path, free_port, sessions):  # noqa: F811  (fixture)
    with small_disk(tmp_path, 512) as disk:  # fills a few seconds in: the platform is heaving by then
        s = sessions(free_port(), disk / "session.mcap", duration_s=20.0)
        events = s.open_events()
        live = LiveStates(s.endpoint)
        try:
            failed = events.wait("recorder", "recording_failed", 60)
            ramp = s.wait_line(r"^platform: ramp to neutral from t = ([0-9.]+) s, cross-fade over ([0-9.]+) s", 30)
            end_t = float(ramp.group(1)) + float(ramp.group(2))
            s.wait_line(r"^platform at neutral: heave [+-]0\.0000 m at t = ", 30)
            s.wait_line(r"^disarm: ", 10)
            disarmed = events.wait("plant", "disarmed", 10)
            code = s.finish(60)
        finally:
            live.close()
            events.close()
    said = "".join(s.stdout) + s.stderr
    safe = [e.detail for e in events.seen if e.source == "plant" and e.kind == "safe_entered"]
    if safe and all(d.startswith("stale_command") for d in safe):
        pytest.skip(f"the host stalled the loop for > 3 periods; the deadman went SAFE: {safe}")
    assert not safe, said
    assert code == 1 and "ENOSPC" in failed.detail, said
    assert "adapter disarmed: operator disarm from ARMED" in said and "Traceback" not in said, said
    assert "hil run: FAILED: recording failed: " in said, said
    assert disarmed.header.t >= end_t - 1e-6, (disarmed.header.t, end_t)  # not before the ramp's end
    states = sorted(live.plant)
    assert "SAFE" not in {arm for _t, _h, arm in states}, said
    after = [st for st in states if st[0] >= failed.header.t]
    first_off = next(i for i, st in enumerate(after) if st[2] == "DISARMED")
    ramp_states = after[:first_off]  # from the failure up to the disarm: armed all through, compensating
    assert ramp_states and all(arm == "ARMED" for _t, _h, arm in ramp_states), said
    assert ramp_states[-1][0] >= end_t - 0.05 and after[first_off][0] >= end_t - 1e-6  # armed until the end
    heave = [h for _t, h, _arm in ramp_states]
    assert max(abs(h) for h in heave) > 0.01  # the platform was still heaving after the failure
    # A ramp, not a step, on the generator's own stream: the plant holds a late platform sample and then
    # catches up, which on a loaded host looks like a step between plant/state samples (seen: 3.2 m/s).
    commanded = sorted(st for st in live.platform if failed.header.t <= st[0] <= end_t + 1e-6)
    assert len(commanded) > 10, commanded
    rates = [abs(b[1] - a[1]) / (b[0] - a[0]) for a, b in itertools.pairwise(commanded) if b[0] > a[0]]
    assert max(rates) < 0.01 / 0.005, max(rates)  # under 10 mm a 5 ms period
    assert abs(commanded[-1][1]) < 1e-4, commanded[-1]  # the generator's ramp ends at neutral
    assert abs(after[first_off][1]) < 1e-9  # at neutral when the adapter is disarmed
