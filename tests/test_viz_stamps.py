"""The 3-D scene of a recording plays in step with its plots: viz/platform's and viz/crane's Foxglove timestamps
are on the clock of the MCAP log time (what Foxglove plays a file on and the layout's plots use), in lockstep
recordings too, where a service's session clock runs faster or slower than the recorder's wall clock."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from mcap.reader import make_reader

from hil.scenario.schema import load_scenario
from hil.sim.session import simulate
from hil.transport import keys

ROOT = Path(__file__).resolve().parents[1]
SHORT = ["duration_s=1.5", "platform.spec.ramp_s=1.0"]


def _stamp_ns(ts) -> int:
    return ts.seconds * 1_000_000_000 + ts.nanos


def viz_and_state_times(path: Path) -> dict[str, list[tuple[int, int]]]:
    """Per viz stream: (Foxglove timestamp, log time) of each message; per state stream: (0, log time)."""
    out: dict[str, list[tuple[int, int]]] = {}
    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages():
            name = channel.topic.removeprefix("hil/local/")
            if name == "viz/platform":
                stamps = [_stamp_ns(FrameTransform.FromString(message.data).timestamp)]
            elif name == "viz/crane":
                scene = SceneUpdate.FromString(message.data)
                stamps = [_stamp_ns(e.timestamp) for e in scene.entities]
                assert len(stamps) == 1
            elif name in ("platform/state", "plant/state"):
                stamps = [0]
            else:
                continue
            out.setdefault(name, []).append((stamps[0], message.log_time))
    return out


def assert_viz_in_step_with_the_plots(path: Path, periods: int) -> None:
    """Each viz message is stamped with its log time, and that time is within one viz interval (VIZ_DECIMATION
    periods, the scene's own refresh) of the log time of its period's state, which the plots draw: in playback the
    scene is never a refresh away from the plots. (Its own period's state is not a bound: it goes on another
    publisher and QoS lane, and arrives a little after the viz message now and then; measured in lockstep under
    load: 0.03-6 ms after it, 1-2 periods. Before the fix the stamps ran on the services' session clocks, up to
    1.8 s off the log time in a 3 s run.)"""
    times = viz_and_state_times(path)
    for viz, state in (("viz/platform", "platform/state"), ("viz/crane", "plant/state")):
        n = len(times[state])  # the platform generator publishes one state past the last period in lockstep
        assert n in (periods, periods + 1)
        assert len(times[viz]) == (n + keys.VIZ_DECIMATION - 1) // keys.VIZ_DECIMATION
        for i, (stamp_ns, log_ns) in enumerate(times[viz]):
            assert stamp_ns == log_ns, f"{viz} #{i}: stamp {stamp_ns} ns, log time {log_ns} ns"
            k, d = i * keys.VIZ_DECIMATION, keys.VIZ_DECIMATION
            assert times[state][max(k - d, 0)][1] <= log_ns, f"{viz} of period {k} logged before {state} {k - d}"
            if k + d < n:
                assert log_ns <= times[state][k + d][1], f"{viz} of period {k} logged after {state} {k + d}"


def test_hil_sim_recordings_stamp_the_scene_with_its_log_time(tmp_path):
    path = tmp_path / "sim.mcap"
    simulate(load_scenario("paper-c-pitch", SHORT), path)
    assert_viz_in_step_with_the_plots(path, 300)


@pytest.mark.slow
def test_the_recorder_stamps_a_lockstep_scene_with_its_log_time(tmp_path):
    """Lockstep: the platform generator and the plant adapter stamp their viz messages on their own session clocks;
    the recorder sets those stamps to its receive time (the log time), as it stamps the viz/crane_tf it derives."""
    path = tmp_path / "run.mcap"
    proc = subprocess.run([sys.executable, "-m", "hil.cli.main", "run", "paper-c-pitch", "--mode", "lockstep",
                           "--out", str(path), *(a for kv in SHORT for a in ("--set", kv))],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert_viz_in_step_with_the_plots(path, 300)
