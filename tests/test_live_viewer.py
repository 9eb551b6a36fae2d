"""The live viewer (hil.playback.live_viewer): `hil run --viewer out.rrd` and the logger's decimation and drop counts.

The lockstep session of this module also checks that a `hil run` recording replays to 0 with
`hil replay --controller` (one session, two checks: sessions are the slow part).
"""
from __future__ import annotations

import os
from collections import Counter
from pathlib import Path

import pytest

os.environ["RERUN_ANALYTICS"] = "0"  # before rerun is imported anywhere in this process

from hil.cli import main as cli  # noqa: E402
from hil.messages.codec import header, plant_state  # noqa: E402
from hil.playback.live_viewer import LiveLogger, open_sink  # noqa: E402
from hil.playback.replay import replay_controller  # noqa: E402

EXPECTED_ENTITIES = {
    "/world", "/world/platform", "/world/platform/deck", "/world/platform/crane", "/world/platform/crane/payload",
    "/events", "/streams/plant/state/q", "/streams/plant/state/tool_global", "/streams/plant/state/heave",
    "/streams/controller/command/u", "/streams/controller/status/lqr_velocity", "/streams/platform/state/heave",
    "/streams/plant/measurement/joint_angle",
}


def _rrd_rows(path: Path) -> Counter:
    import rerun.chunk

    rows: Counter = Counter()
    for chunk in rerun.chunk.RrdReader(path).stream().to_chunks():
        rows[chunk.entity_path] += 0 if chunk.is_static else chunk.num_rows
    return rows


@pytest.fixture(scope="module")
def live_run(tmp_path_factory):
    from hil.session.run import run_session

    root = tmp_path_factory.mktemp("live")
    rrd, mcap = root / "out.rrd", root / "run.mcap"
    outcome = run_session("paper-c", ["duration_s=2"], out=mcap, viewer=str(rrd), verbose=False)
    # the viewer is judged here, not the services' shutdown on a loaded machine: every tick ran
    assert outcome.ticks_done == outcome.ticks_total == 400, outcome.failures
    assert not [f for f in outcome.failures if "viewer" in f], outcome.failures
    return rrd, mcap, outcome


def test_hil_run_viewer_writes_an_rrd_with_the_review_entities(live_run):
    rrd, mcap, _ = live_run
    rows = _rrd_rows(rrd)
    assert EXPECTED_ENTITIES <= set(rows), sorted(EXPECTED_ENTITIES - set(rows))
    # 2 s at the taps' 20 Hz of session time: 40 rows per stream (fewer only if samples were dropped)
    for entity in ("/streams/plant/state/q", "/world/platform/crane", "/streams/controller/command/u"):
        assert 20 <= rows[entity] <= 41, (entity, rows[entity])
    assert rows["/events"] >= 1
    # the same entity paths as `hil review`'s .rrd of the recording
    from hil.review import open_session
    from hil.review.rrd import write_rrd

    review_rrd = write_rrd(open_session(mcap), rrd.with_name("review.rrd"), progress=False)
    review = set(_rrd_rows(review_rrd))
    live = {e for e in rows if not e.startswith("/__")}
    assert live <= review, sorted(live - review)


def test_a_lockstep_run_replays_to_zero_difference(live_run):
    _, mcap, outcome = live_run
    assert outcome.exit_codes.get("recorder") == 0, outcome.failures  # a complete recording to replay
    result = replay_controller(mcap)
    assert result.compared == 400
    assert result.max_abs < 1e-12
    assert cli.main(["replay", str(mcap), "--controller", "--quiet"]) == 0


def _plant_state_payload(seq: int, t: float, boot: str = "b") -> bytes:
    from hil.plant.model import PlantTruth

    truth = PlantTruth(q=(0.0, 0.0, 0.0, 0.1), qd=(0.0,) * 4, tool_local=(1.0, 1.0), tool_global=(1.0, 1.0),
                       payload_global=(1.0, 0.5), spool=(0.0,) * 3, p_piston=(1e6,) * 3, cylinder_position=(0.1,) * 3)
    return plant_state(header(t, seq, boot, 0, "plant/state"), truth, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), "ARMED", True)


def test_logger_decimates_to_its_rate_and_counts_gaps_as_drops(tmp_path):
    rec = open_sink(str(tmp_path / "unit.rrd"), "s")
    logger = LiveLogger(rec, "s", (1.0, 0.6, 0.5), rate_hz=50.0, strict=True)
    for k in range(200):  # 1 s at 200 Hz, with seq 100..109 lost on the way
        if not 100 <= k < 110:
            logger.ingest("hil/s/plant/state", _plant_state_payload(k, k * 0.005))
    logger.ingest("hil/s/plant/state", b"\xff\xff not protobuf")
    logger.ingest("hil/other/plant/state", _plant_state_payload(0, 0.0))  # another session: ignored
    logger.flush()
    rec.flush()
    rec.disconnect()
    st = logger.stats
    assert st.dropped == 10 and st.undecodable == 1 and st.log_errors == 0
    # one in 4 (every 0.02 s) up to k = 96, then the grid restarts at k = 110 after the gap: 25 + 23
    assert st.kept == 48 and st.kept + st.decimated == 190
    rows = _rrd_rows(tmp_path / "unit.rrd")
    assert rows["/streams/plant/state/q"] == 48 and rows["/world/platform/crane"] == 48


def test_run_parser_takes_a_viewer_sink():
    parser = cli.build_parser()
    assert parser.parse_args(["run", "paper-c", "--viewer", "x.rrd"]).viewer == "x.rrd"
    assert parser.parse_args(["run", "paper-c", "--viewer"]).viewer == ""
    assert parser.parse_args(["run", "paper-c"]).viewer is None


def test_a_lockstep_recording_carries_the_urdfs_frames_of_the_plants_truth(live_run):
    """`hil run`'s recorder writes viz/crane_tf (foxglove.FrameTransforms) off the loop: one per decimated
    plant/state, at its MCAP sequence and log time, equal to the URDF's kinematics of the recorded truth."""
    from crane_tf_check import check_crane_tf

    _, mcap, outcome = live_run
    assert outcome.exit_codes.get("recorder") == 0, outcome.failures
    assert check_crane_tf(mcap) == 40  # 2 s at 200 Hz, every 10th period
