"""Synchronized recording with real processes: clock offsets corrected in the file, nothing lost in a cut.

Both read the MCAP back with the independent `mcap` reader. The link cut runs in network
namespaces the test makes (hil.testing.netns): the publisher on one host, router and recorder on the
other, the publisher's veth taken down for 3 s. Waits are on process output and on the
recorder's progress queryable, with timeouts; the only timed wait is the cut itself.
"""
from __future__ import annotations

import json
import os
import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from hil.messages import message_class_by_name
from hil.testing import netns
from hil.transport.recovery import RECOVERY_WINDOW_S

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.slow
MS = 1_000_000


def read_mcap(path: Path) -> tuple[dict[str, dict[str, str]], list[tuple[str, object, object]]]:
    """(metadata by name, last wins; [(topic, mcap message, decoded protobuf)]) via the mcap reader alone."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        out = []
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            cls = message_class_by_name(schema.name)
            out.append((channel.topic, message, cls.FromString(message.data)))
    return metadata, out


def test_an_injected_clock_offset_is_measured_and_corrected_in_the_file(tmp_path):
    injected_ns = 250 * MS
    out = tmp_path / "offset.mcap"
    env = dict(os.environ, HIL_FAKE_CLOCK_OFFSET_NS=f"controller={injected_ns}")
    done = subprocess.run([sys.executable, "-m", "hil.cli.main", "run", "paper-c", "--set", "duration_s=2.0",
                           "--out", str(out)], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    metadata, messages = read_mcap(out)

    clocks = json.loads(metadata["hil.sync"]["clock"])
    (controller,) = [c for c in clocks.values() if c["service"] == "controller"]
    assert abs(controller["offset_ns"] - injected_ns) <= max(controller["uncertainty_ns"], 2 * MS), controller
    for c in clocks.values():
        if c["service"] != "controller":
            assert abs(c["offset_ns"]) <= max(c["uncertainty_ns"], 2 * MS), c
    session = metadata["hil.session"]
    assert abs(json.loads(session["clock_offsets_ns"])[f"controller@{controller['host']}"] - injected_ns) < 5 * MS

    sync = [d for tp, _m, d in messages if tp.endswith("/recorder/clock_sync") and d.service == "controller"]
    assert sync and all(abs(d.offset_ns - injected_ns) <= max(d.uncertainty_ns, 2 * MS) for d in sync)

    # each message is corrected by the estimate of its time: within that estimate's bound (a loaded host: wider)
    tolerance_ns = max(5 * MS, max(d.uncertainty_ns for d in sync) + MS)
    commands = [(m, d) for tp, m, d in messages if tp.endswith("/controller/command")]
    assert len(commands) == 400
    for m, d in commands:
        # the raw sender time stays in the header; MCAP publish_time is on the recorder's clock
        assert abs((d.header.publish_time_ns - m.publish_time) - injected_ns) <= tolerance_ns
        # so a message is received after it was sent (uncorrected, it would be 250 ms "before")
        assert m.log_time - m.publish_time > -tolerance_ns
    for tp, m, d in messages:
        if tp.endswith("/plant/measurement"):
            assert abs(d.header.publish_time_ns - m.publish_time) <= 5 * MS  # the plant's clock is not shifted
    assert json.loads(metadata["hil.sync"]["uncorrected_messages"]) == {}


def test_a_hole_zenoh_leaves_open_is_asked_of_the_publishers_cache(tmp_path):
    """Samples the recorder takes as lost in transit (fault injection: Zenoh's recovery thinks it delivered
    them) come back from the publishers' caches: the file has every seq, and states no loss."""
    from test_realtime_support import take_turn

    out = tmp_path / "asked.mcap"
    # Early samples (0.3-0.5 s): a hole is asked for once it is 1 s old, in the recorder's next clock round.
    env = dict(os.environ, HIL_FAULT_RECORDER_SKIP="platform/state=100-104,plant/measurement=60-60")
    with take_turn():  # real-time sessions of parallel workers take turns
        done = subprocess.run([sys.executable, "-m", "hil.cli.main", "run", "paper-c", "--mode", "real-time",
                               "--set", "duration_s=5.0", "--out", str(out), "--set", "session.fail_on_unplanned_safe=false",
                               "--set", "session.max_missed_fraction=1.0"], cwd=ROOT, env=env,
                              capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    metadata, messages = read_mcap(out)
    for stream in ("platform/state", "plant/measurement"):
        seqs = sorted(d.header.seq for tp, _m, d in messages if tp.endswith(stream))
        # Every seq, the skipped ones included (a busy host may make the generator skip periods it cannot
        # catch up with: fewer samples, still numbered without a gap, seen as 790 of 1000 with one busy process).
        assert seqs == list(range(len(seqs))) and len(seqs) > 105, f"{stream}: {len(seqs)} samples, holes"
    loss = json.loads(metadata["hil.sync"]["loss"])
    assert loss["lost_samples"] == 0 and loss["cache_asks"] >= 2, loss
    assert not [d for tp, _m, d in messages if tp.endswith("/events") and d.kind == "recording_loss"]


class Proc:
    """A process in a namespace host with its stdout lines in a queue."""

    def __init__(self, argv: list[str], env: dict[str, str]):
        self.process = subprocess.Popen(argv, cwd=ROOT, env=env, text=True, stdout=subprocess.PIPE,
                                        stderr=subprocess.PIPE)
        self.lines: queue.SimpleQueue = queue.SimpleQueue()
        self.stderr: list[str] = []
        threading.Thread(target=self._pump, daemon=True).start()
        threading.Thread(target=lambda: self.stderr.extend(self.process.stderr), daemon=True).start()

    def _pump(self) -> None:
        for line in self.process.stdout:
            self.lines.put(line.rstrip("\n"))
        self.lines.put(None)

    def wait_line(self, prefix: str, timeout_s: float) -> str:
        deadline = time.monotonic() + timeout_s
        while True:
            line = self.lines.get(timeout=max(0.01, deadline - time.monotonic()))
            if line is None:
                raise AssertionError(f"exited before {prefix!r}: {''.join(self.stderr)[-2000:]}")
            if line.startswith(prefix):
                return line

    def stop(self, timeout_s: float = 15.0) -> int:
        if self.process.poll() is None:
            self.process.terminate()
        try:
            return self.process.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.process.kill()
            return self.process.wait()


# Waits (in the recorder's host) until the publisher's run is over (Unix ns end_ns) and the recorder
# holds platform/state 0..last with no hole: prints "complete" or, at the timeout, what it saw.
_PROBE = """
import json, sys, time
from hil.transport.client import OperatorClient
from hil.transport.config import ZenohEndpoints
endpoint, session, end_ns, timeout_s = sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4])
key = f"hil/{session}/platform/state"
deadline = time.monotonic() + timeout_s
seen = None
with OperatorClient(ZenohEndpoints(mode="client", connect=(endpoint,))) as c:
    while time.monotonic() < deadline:
        for body in c.query(f"hil/{session}/recorder/progress", b"", 1.0):
            seen = json.loads(body)["topics"].get(key)
        if time.time_ns() > end_ns and seen and seen[0] == seen[1] + 1:
            print("complete", seen, flush=True)
            break
        time.sleep(0.1)  # polling interval of a query, not a synchronisation
    else:
        print("incomplete", seen, flush=True)
"""


@pytest.mark.skipif(netns.available() is not None, reason=str(netns.available()))
def test_a_three_second_link_cut_loses_nothing_from_the_recording(tmp_path):
    session, duration_s, rate_hz, cut_s = "cut", 6.0, 200, 3.0
    assert cut_s < RECOVERY_WINDOW_S
    periods = int(duration_s * rate_hz)
    out = tmp_path / "cut.mcap"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    scenario = ["--scenario", "paper-c", "--set", f"duration_s={duration_s}"]
    with netns.NamespaceHosts(["ops", "rig"]) as net:
        endpoint = f"tcp/{net.address('ops')}:7447"
        common = ["--session", session, "--connect", endpoint, "--time-mode", "real-time", "--lease-ms", "1000",
                  *scenario]
        router = Proc(net.argv("ops", [sys.executable, "-m", "hil.transport.router", "--listen", endpoint,
                                       "--lease-ms", "1000"]), env)
        procs = [router]
        try:
            router.wait_line("ready", 30)
            recorder = Proc(net.argv("ops", [sys.executable, "-m", "services.recorder", *common, "--out", str(out)]),
                            env)
            procs.append(recorder)
            recorder.wait_line("ready recorder", 60)
            t0_ns = time.time_ns() + int(4e9)  # the platform's imports take seconds on a loaded host
            platform = Proc(net.argv("rig", [sys.executable, "-m", "services.platform_generator", *common,
                                             "--t0-ns", str(t0_ns)]), env)
            procs.append(platform)
            platform.wait_line("ready platform", 60)
            cut_at_ns = max(t0_ns, time.time_ns()) + int(1e9)
            assert cut_at_ns + cut_s * 1e9 < t0_ns + duration_s * 1e9 - 0.5e9, "started too late to cut mid-run"
            threading.Event().wait((cut_at_ns - time.time_ns()) / 1e9)
            net.link_down("rig")
            threading.Event().wait(cut_s)  # the cut itself
            net.link_up("rig")
            end_ns = t0_ns + int((duration_s + 0.5) * 1e9)
            probe = subprocess.run(net.argv("ops", [sys.executable, "-c", _PROBE, endpoint, session, str(end_ns),
                                                    "20"]), cwd=ROOT, env=env, capture_output=True, text=True,
                                   timeout=60)
            assert probe.stdout.startswith("complete"), probe.stdout + probe.stderr
            assert platform.stop() == 0, "".join(platform.stderr)[-2000:]
            assert recorder.stop() == 0, "".join(recorder.stderr)[-2000:]
        finally:
            for p in reversed(procs):
                p.stop()

    metadata, messages = read_mcap(out)
    states = [(m, d) for tp, m, d in messages if tp == f"hil/{session}/platform/state"]
    seqs = sorted(d.header.seq for _m, d in states)
    # header.seq counts what was published (a late period is skipped, never bunched): no hole, no repeat
    assert seqs == list(range(len(seqs))), f"missing {sorted(set(range(seqs[-1])) - set(seqs))[:10]}"
    assert len(seqs) >= 0.8 * periods, f"{len(seqs)} of {periods} periods published"
    # The cut was real: the samples published during it reached the file only after the link came back.
    # (those of the cut's first cut_s - 1 s arrive > 1 s late; half of them, as a loaded host skips periods)
    late = [d.header.seq for m, d in states if m.log_time - m.publish_time > 1.0e9]
    assert len(late) >= 0.5 * (cut_s - 1.0) * rate_hz, f"only {len(late)} samples arrived late"
    events = [(d.kind, d.detail) for tp, _m, d in messages if tp == f"hil/{session}/events"]
    assert any(kind == "liveliness_lost" and "platform" in detail for kind, detail in events), events
    loss = json.loads(metadata["hil.sync"]["loss"])
    assert loss["lost_samples"] == 0 and loss["gaps"] == [], loss
    assert not [d for tp, _m, d in messages if tp == f"hil/{session}/recorder/loss"]
