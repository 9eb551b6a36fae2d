"""`hil sim` writes an MCAP that follows the contract, read back with the independent reader."""
from __future__ import annotations

import json

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from hil.review.series import load_session
from hil.scenario.schema import load_scenario
from hil.sim.session import simulate

SESSION_STREAMS = ("platform/state", "plant/measurement", "plant/state", "controller/command", "controller/status")


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "paper-c.mcap"
    outcome = simulate(load_scenario("paper-c", ["duration_s=1.0"]), path)
    return path, outcome


def test_mcap_reads_back_through_the_independent_reader_with_contract_fields(recorded):
    path, _ = recorded
    seen: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count > 0
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert schema.encoding == "protobuf" and channel.message_encoding == "protobuf"
            seen.setdefault(channel.topic, []).append((message, decoded))
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    for stream in SESSION_STREAMS:
        msgs = seen[f"hil/local/{stream}"]
        assert len(msgs) == 200
        seqs = [d.header.seq for _, d in msgs]
        assert seqs == list(range(200)), "seq counts from 0 with no gaps"
        assert len({d.header.boot for _, d in msgs}) == 1
    state = seen["hil/local/plant/state"][10][1]
    assert len(state.q) == 4 and len(state.qd) == 4 and len(state.tool_local) == 2
    assert len(state.tool_global) == 2 and len(state.u_applied) == 3
    assert state.tool_global[1] == pytest.approx(state.tool_local[1] + state.heave)
    command = seen["hil/local/controller/command"][10][1]
    assert len(command.u) == 3 and command.measurement_seq == 10
    status = seen["hil/local/controller/status"][10][1]
    for name in ("x_ref", "xd_ref", "qd_ref"):
        assert len(getattr(status, name)) in (2, 3)
    assert {"hil/local/viz/platform", "hil/local/viz/crane"} <= set(seen)
    config = json.loads(metadata["hil.session"]["config"])
    assert config["scenario"]["name"] == "paper-c"
    assert len(config["controller_design"]["lqr4_K"]) == 4
    assert metadata["hil.session"]["mode"] == "sim"


def test_publish_time_and_log_time_follow_session_time(recorded):
    path, _ = recorded
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        rows = [(m.log_time, m.publish_time, d.header.t, d.header.publish_time_ns)
                for _, c, m, d in reader.iter_decoded_messages(topics=["hil/local/plant/state"])]
    log, pub, t_ns, hdr_pub = (np.array(v, dtype=np.int64) for v in zip(*rows[:1] + rows[1:]))
    t = np.array([r[2] for r in rows])
    assert np.all(np.diff(log) > 0)
    assert np.all(np.abs(np.diff(log) - np.round(np.diff(t) * 1e9)) <= 1)
    assert np.array_equal(pub, hdr_pub)


def test_metrics_from_the_recording_equal_metrics_from_memory(recorded):
    path, outcome = recorded
    from_memory = simulate(load_scenario("paper-c", ["duration_s=1.0"]), None).metrics
    assert outcome.metrics == pytest.approx(from_memory, nan_ok=True)


def test_same_seed_same_numbers_other_seed_different(tmp_path):
    runs = []
    for seed in (7, 7, 8):
        path = tmp_path / f"s{seed}-{len(runs)}.mcap"
        simulate(load_scenario("paper-a", ["duration_s=0.5", f"seed={seed}"]), path)
        runs.append(load_session(path)[0])
    assert np.array_equal(runs[0].q, runs[1].q) and np.array_equal(runs[0].u, runs[1].u)
    assert not np.array_equal(runs[0].u, runs[2].u)


def test_transport_delay_option_changes_the_response_but_not_the_setup():
    base = simulate(load_scenario("paper-c", ["duration_s=12.0"]), None).metrics
    delayed = simulate(load_scenario("paper-c", ["duration_s=12.0", "transport.delay_s=0.004"]), None).metrics
    assert delayed["C_tool_vertical_rms_m"] != base["C_tool_vertical_rms_m"]
    assert delayed["C_efficiency"] > 0.9  # a 4 ms delay degrades but does not break compensation


def test_a_sim_recording_carries_the_urdf_and_its_frames_on_a_pitching_deck(tmp_path):
    """`hil sim` attaches the crane's URDF as `hil run` does and writes viz/crane_tf: the URDF's frames of the
    recorded truth (the deck pitches, so the swing joint's conversion from the absolute q4 is exercised)."""
    from crane_tf_check import check_crane_tf

    from hil.review.urdf import URDF_ATTACHMENT, crane_urdf
    from hil.scenario.build import build

    loaded = load_scenario("paper-c", ["duration_s=0.5", "platform.profile='spec'",
                                       "platform.spec={kind='sine', amplitude_m=0.05, frequency_hz=0.5, ramp_s=0.5, "
                                       "tilt={frequency_hz=0.5, pitch_amplitude_rad=0.03}}",
                                       "plant.rig.geometry.link2_length_m=0.63"])
    path = tmp_path / "tilt.mcap"
    simulate(loaded, path)
    with open(path, "rb") as f:
        attachments = {a.name: a for a in make_reader(f).iter_attachments()}
    assert attachments[URDF_ATTACHMENT].media_type == "application/xml"
    assert attachments[URDF_ATTACHMENT].data.decode() == crane_urdf(build(loaded).plant.rig)  # the true rig's
    assert check_crane_tf(path) == 10  # 0.5 s: periods 0, 10, ..., 90
    with open(path, "rb") as f:
        pitches = [abs(d.orientation_rpy[1]) for _, _, _, d in make_reader(f, decoder_factories=[DecoderFactory()])
                   .iter_decoded_messages(topics=["hil/local/platform/state"])]
    assert max(pitches) > 0.005  # the deck did turn
