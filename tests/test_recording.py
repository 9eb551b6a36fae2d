"""McapRecorder -> independent mcap reader round trips; torn files; recover; columns."""

import json
import pathlib
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from google.protobuf import descriptor_pool, message_factory
from google.protobuf.descriptor_pb2 import FileDescriptorSet
from google.protobuf.json_format import MessageToDict
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Message as McapMessage
from mcap.stream_reader import breakup_chunk
from mcap_protobuf.decoder import DecoderFactory

from hil.messages import (
    ControllerStatus, Event, EventKind, FrameTransform, Health, Log, PlantMeasurement, PlantState,
    PlatformState, SceneUpdate, ValveCommand, make_header,
)
from hil.recording import McapRecorder, open_recording, recover

REPO = pathlib.Path(__file__).resolve().parents[1]
T0_NS = 1_700_000_000_000_000_000
STATE_TOPIC = "hil/test/plant/state"


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def plant_state(i: int) -> PlantState:
    return PlantState(
        header=make_header(i * 5e-4, i, "boot-1", T0_NS + i), q=[0.1, 0.2, 0.3, 0.01 * i],
        qd=[1.0, 2.0, 3.0, 4.0], tool_local=[1.2, 0.4], tool_global=[1.2, 0.45 + i],
        u_applied=[0.1, -0.2, 0.3], spool=[0.1, -0.2, 0.3], p_piston=[1e6, 2e6, 3e6],
        cylinder_position=[0.1, 0.2, 0.3], heave=0.05 * i, heave_rate=0.1, heave_accel=-0.2,
        arm_state="ARMED" if i % 2 else "SAFE", load_holding_open=bool(i % 2), payload_global=[1.0, 0.1],
    )


def sample_messages():
    """One populated instance of every message type, keyed by topic."""
    h = make_header(1.5, 3, "boot-x", T0_NS)
    transform = FrameTransform(parent_frame_id="world", child_frame_id="platform")
    transform.timestamp.FromNanoseconds(T0_NS)
    transform.translation.z = 0.12
    transform.rotation.w = 1.0
    log = Log(level=Log.WARNING, message="stale_command: 3 periods", name="plant")
    log.timestamp.FromNanoseconds(T0_NS)
    scene = SceneUpdate()
    entity = scene.entities.add(frame_id="world", id="boom")
    entity.cubes.add().size.x = 1.0
    entity.lines.add().points.add(x=1.0, y=2.0)
    return {
        STATE_TOPIC: plant_state(3),
        "hil/test/plant/measurement": PlantMeasurement(
            header=h, encoder_counts=[1024, -77], joint_angle=[0.1, -0.2], telescope_position=0.25,
            pendulum_gyro_rate=0.3, pendulum_specific_force=[0.1, 9.8], p_piston=[1e5, 2e5, 3e5],
            platform_leg_length=[1.0, 1.1, 1.2, 1.3, 1.4, 1.5], arm_state="ARMED"),
        "hil/test/platform/state": PlatformState(
            header=h, heave=0.1, heave_rate=0.2, heave_accel=0.3, position=[0, 0, 0.1],
            orientation_rpy=[0.01, 0.02, 0.0], velocity=[0, 0, 0.2, 0, 0, 0], acceleration=[0] * 6,
            leg_length=[1.0] * 6, profile="regular A=0.1 T=5", ramping=True),
        "hil/test/controller/command": ValveCommand(header=h, u=[0.5, -0.5, 1.0], measurement_seq=41),
        "hil/test/controller/status": ControllerStatus(
            header=h, x_ref=[1.0, 0.5], xd_ref=[0.0, 0.1], qd_ref=[0.1, 0.2, 0.3], lqr_accel=0.4,
            lqr_velocity=0.05, lqr_offset=0.01, q4_estimate=0.02, q4_rate_estimate=-0.1,
            tool_measured=[1.0, 0.49], valve_scale=0.8, swing_damping="lqr4"),
        "hil/test/controller/health": Health(
            header=h, service="controller", loop_exec_p50_s=1e-4, loop_exec_max_s=1e-3,
            period_jitter_p99_s=2e-4, overruns=1, rejected_inputs=2, seq_gaps=3, drops=4, rate_hz=200.0),
        "hil/test/events": Event(header=h, source="plant", kind=EventKind.SAFE_ENTERED, detail="e-stop"),
        "hil/test/viz/platform_pose": transform,
        "hil/test/viz/log": log,
        "hil/test/viz/scene": scene,
    }


def write_states(path, count, *, flush_every=None, clock=None, **options):
    """Write ``count`` PlantStates; advance the fake clock past the flush interval every
    ``flush_every`` messages. Returns the payloads."""
    clock = clock or FakeClock()
    payloads = [plant_state(i).SerializeToString() for i in range(count)]
    with McapRecorder(path, clock=clock, **options) as recorder:
        recorder.add_channel(STATE_TOPIC, PlantState)
        recorder.add_metadata("hil.session", {"config": "{}", "mode": "lockstep"})
        for i, payload in enumerate(payloads):
            if flush_every and i and i % flush_every == 0:
                clock.now += 0.125  # exact in binary: no rounding below the interval
            recorder.write(STATE_TOPIC, payload, T0_NS + i, T0_NS + i, i)
    return payloads


def read_all(path):
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        return [(m.channel.topic, m.message, m.decoded_message) for m in reader.iter_decoded_messages()]


# -- round trips through the independent reader ----------------------------------------------
def test_every_message_type_round_trips(tmp_path):
    path = tmp_path / "all.mcap"
    samples = sample_messages()
    with McapRecorder(path) as recorder:
        for topic, message in samples.items():
            recorder.add_channel(topic, type(message))
        for k, (topic, message) in enumerate(samples.items()):
            assert recorder.write(topic, message.SerializeToString(), T0_NS + k, T0_NS - k, sequence=k)
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count == len(samples)
        schemas = {s.name: s for s in summary.schemas.values()}
        assert len(schemas) == len(samples)  # one schema per type
        assert all(s.encoding == "protobuf" for s in schemas.values())
        assert all(c.message_encoding == "protobuf" for c in summary.channels.values())
        seen = {}
        for item in reader.iter_decoded_messages():
            seen[item.channel.topic] = item
    assert set(seen) == set(samples)
    for k, (topic, original) in enumerate(samples.items()):
        item = seen[topic]
        assert item.schema.name == original.DESCRIPTOR.full_name
        assert item.message.data == original.SerializeToString()  # verbatim, no re-encoding
        assert (item.message.log_time, item.message.publish_time, item.message.sequence) == (T0_NS + k, T0_NS - k, k)
        assert MessageToDict(item.decoded_message) == MessageToDict(original)


def test_schema_alone_decodes_without_our_classes(tmp_path):
    """A reader with only the file (no heave_hil_pb2) rebuilds every type from the schema."""
    path = tmp_path / "all.mcap"
    samples = sample_messages()
    with McapRecorder(path) as recorder:
        for k, (topic, message) in enumerate(samples.items()):
            recorder.add_channel(topic, type(message))
            recorder.write(topic, message.SerializeToString(), T0_NS + k, T0_NS + k)
    with open(path, "rb") as stream:
        for schema, channel, record in make_reader(stream).iter_messages():
            pool = descriptor_pool.DescriptorPool()  # empty: nothing of ours, nothing of foxglove
            for proto in FileDescriptorSet.FromString(schema.data).file:
                pool.Add(proto)
            cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
            assert cls is not type(samples[channel.topic])
            assert MessageToDict(cls.FromString(record.data)) == MessageToDict(samples[channel.topic])


def test_schema_alone_decodes_in_a_process_without_hil(tmp_path):
    path = tmp_path / "one.mcap"
    with McapRecorder(path) as recorder:
        recorder.add_channel(STATE_TOPIC, PlantState)
        recorder.write(STATE_TOPIC, plant_state(5).SerializeToString(), T0_NS, T0_NS)
    script = textwrap.dedent("""
        import sys
        sys.modules["hil"] = None  # any import of our package fails
        from mcap.reader import make_reader
        from mcap_protobuf.decoder import DecoderFactory
        with open(sys.argv[1], "rb") as f:
            for m in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
                print(m.decoded_message.header.seq, list(m.decoded_message.q))
    """)
    out = subprocess.run([sys.executable, "-c", script, str(path)], capture_output=True, text=True,
                         check=True, cwd=tmp_path).stdout
    assert out.strip() == "5 [0.1, 0.2, 0.3, 0.05]"


def test_metadata_and_attachment_round_trip(tmp_path):
    path = tmp_path / "meta.mcap"
    config = json.dumps({"geometry": {"L1": 1.0}, "seeds": [1, 2]})
    with McapRecorder(path) as recorder:
        recorder.add_metadata("hil.session", {"config": config, "mode": "real-time", "schema_version": "1"})
        recorder.add_metadata("hil.clock_offsets", {"host-b": "0.000012"})
        recorder.add_attachment("scenario.toml", b"[plant]\nmass = 2.0\n", media_type="application/toml",
                                log_time_ns=T0_NS)
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        attachments = list(reader.iter_attachments())
    assert metadata == {"hil.session": {"config": config, "mode": "real-time", "schema_version": "1"},
                        "hil.clock_offsets": {"host-b": "0.000012"}}
    assert [(a.name, a.media_type, a.data) for a in attachments] == [
        ("scenario.toml", "application/toml", b"[plant]\nmass = 2.0\n")]
    recording = open_recording(path)
    assert recording.metadata == metadata
    assert recording.attachments[0].data == b"[plant]\nmass = 2.0\n"


def test_metadata_rejects_non_strings(tmp_path):
    with McapRecorder(tmp_path / "m.mcap") as recorder:
        with pytest.raises(TypeError, match="keys and values must be str"):
            recorder.add_metadata("hil.session", {"seed": 3})


def test_add_channel_same_topic(tmp_path):
    with McapRecorder(tmp_path / "c.mcap") as recorder:
        first = recorder.add_channel(STATE_TOPIC, PlantState)
        assert recorder.add_channel(STATE_TOPIC, PlantState) == first
        with pytest.raises(ValueError, match="already recorded as heave_hil.PlantState"):
            recorder.add_channel(STATE_TOPIC, ValveCommand)


def test_lz4_and_uncompressed_chunks_read_back(tmp_path):
    for compression in ("lz4", "none"):
        path = tmp_path / f"{compression}.mcap"
        payloads = write_states(path, 50, flush_every=10, compression=compression)
        assert [m.data for _, m, _ in read_all(path)] == payloads
        assert len(open_recording(path).stream(STATE_TOPIC)) == 50


# -- telemetry policy ------------------------------------------------------------------------------
def test_bad_writes_are_counted_not_raised(tmp_path):
    path = tmp_path / "bad.mcap"
    good = plant_state(1).SerializeToString()
    with McapRecorder(path) as recorder:
        recorder.add_channel(STATE_TOPIC, PlantState)
        assert recorder.write(STATE_TOPIC, b"\xff\xff\xff", T0_NS, T0_NS) is False
        assert recorder.write(STATE_TOPIC, "text", T0_NS, T0_NS) is False
        assert recorder.write(STATE_TOPIC, None, T0_NS, T0_NS) is False
        assert recorder.write("hil/test/unknown", good, T0_NS, T0_NS) is False
        assert recorder.write(STATE_TOPIC, good, -1, T0_NS) is False
        assert recorder.write(STATE_TOPIC, good, T0_NS, 2**64) is False
        assert recorder.write(STATE_TOPIC, bytearray(good), T0_NS + 1, T0_NS + 1) is True
        assert recorder.write(STATE_TOPIC, good, T0_NS + 2, T0_NS + 2) is True
    stats = recorder.stats
    assert (stats.rejected_payloads, stats.unknown_topics, stats.rejected_times, stats.messages_written) == (3, 1, 2, 2)
    assert [m.data for _, m, _ in read_all(path)] == [good, good]
    assert recorder.write(STATE_TOPIC, good, T0_NS, T0_NS) is False  # after close: counted too


def test_strict_mode_raises(tmp_path):
    with McapRecorder(tmp_path / "strict.mcap", strict=True) as recorder:
        recorder.add_channel(STATE_TOPIC, PlantState)
        with pytest.raises(ValueError, match="not a heave_hil.PlantState"):
            recorder.write(STATE_TOPIC, b"\xff\xff\xff", T0_NS, T0_NS)
        with pytest.raises(ValueError, match="unregistered topic"):
            recorder.write("hil/x", b"", T0_NS, T0_NS)


# -- flush policy --------------------------------------------------------------------------------------
def count_readable(path) -> int:
    recording = open_recording(path)
    return sum(len(recording.stream(t)) for t in recording.topics)


def test_flush_policy_with_fake_clock(tmp_path):
    path = tmp_path / "flush.mcap"
    clock = FakeClock()
    recorder = McapRecorder(path, clock=clock, flush_interval_s=0.1)
    recorder.add_channel(STATE_TOPIC, PlantState)
    payload = plant_state(0).SerializeToString()
    write = lambda n: [recorder.write(STATE_TOPIC, payload, T0_NS, T0_NS) for _ in range(n)]  # noqa: E731
    write(10)
    clock.now = 0.099
    write(1)
    assert count_readable(path) == 0  # still in the open chunk, nothing lost to the OS yet
    clock.now = 0.1
    write(1)  # this write passes the interval: the chunk (12 messages) reaches the OS
    assert open_recording(path).truncated
    assert count_readable(path) == 12
    write(3)
    assert recorder.maybe_flush() is False  # interval not passed since the last flush
    clock.now = 0.25
    assert recorder.maybe_flush() is True  # an idle recorder flushes when polled
    assert count_readable(path) == 15
    recorder.flush()
    assert recorder.stats.flushes >= 3
    recorder.close()
    assert not open_recording(path).truncated
    assert count_readable(path) == 15


def test_background_flush_thread(tmp_path):
    path = tmp_path / "bg.mcap"
    clock = FakeClock()
    with McapRecorder(path, clock=clock, flush_interval_s=0.01, background_flush=True) as recorder:
        recorder.add_channel(STATE_TOPIC, PlantState)
        recorder.write(STATE_TOPIC, plant_state(0).SerializeToString(), T0_NS, T0_NS)
        flushes = recorder.stats.flushes
        clock.now = 1.0
        # Wait on the event itself (the thread's flush), bounded, never a bare sleep.
        for _ in range(500):
            if recorder.stats.flushes > flushes:
                break
            recorder._stop_flusher.wait(0.01)
        assert recorder.stats.flushes > flushes
        assert count_readable(path) == 1


def test_writers_do_not_wait_while_the_flusher_compresses(tmp_path):
    """The background flusher compresses a chunk outside the writers' lock: with its compressor held
    mid-chunk, writes still go through; every message is in the file, in order, once it resumes."""
    import threading

    path = tmp_path / "off-lock.mcap"
    clock = FakeClock()
    compressing, resume = threading.Event(), threading.Event()
    recorder = McapRecorder(path, clock=clock, flush_interval_s=0.01, background_flush=True)
    zstd = recorder._writer._compress

    def held_compress(data):
        compressing.set()
        assert resume.wait(30)
        return zstd(data)

    recorder._writer._compress = held_compress
    recorder.add_channel(STATE_TOPIC, PlantState)
    payloads = [plant_state(i).SerializeToString() for i in range(300)]
    for i in range(100):
        assert recorder.write(STATE_TOPIC, payloads[i], T0_NS + i, T0_NS + i, i)
    clock.now = 1.0  # the flusher's next round seals those 100 and compresses them
    assert compressing.wait(10)
    wrote_more = threading.Event()

    def write_more():
        for i in range(100, 300):
            recorder.write(STATE_TOPIC, payloads[i], T0_NS + i, T0_NS + i, i)
        wrote_more.set()

    writer = threading.Thread(target=write_more)
    writer.start()
    try:
        assert wrote_more.wait(10), "write() waited for the compression"
    finally:
        resume.set()
        writer.join()
        recorder.close()
    assert [m.data for _t, m, _d in read_all(path)] == payloads


# -- torn files and recover --------------------------------------------------------------------------
def chunk_boundaries(path):
    """(end offset, messages in chunk) of every chunk, from the complete file's index."""
    out = []
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
        for index in summary.chunk_indexes:
            stream.seek(index.chunk_start_offset + 9)
            chunk = Chunk.read(ReadDataStream(stream))
            count = sum(isinstance(r, McapMessage) for r in breakup_chunk(chunk))
            out.append((index.chunk_start_offset + index.chunk_length, count))
    return out


def test_truncated_file_reads_up_to_last_complete_chunk_and_recovers(tmp_path):
    full = tmp_path / "full.mcap"
    payloads = write_states(full, 400, flush_every=40)
    data = full.read_bytes()
    boundaries = chunk_boundaries(full)
    assert len(boundaries) == 10
    offsets = sorted({0, 5, 8, 30, 200, len(data) // 3, len(data) // 2, len(data) - 200, len(data) - 1}
                     | {end for end, _ in boundaries[:3]} | {boundaries[4][0] - 1, boundaries[4][0] + 1})
    for offset in offsets:
        torn = tmp_path / f"torn_{offset}.mcap"
        torn.write_bytes(data[:offset])
        expected = sum(count for end, count in boundaries if end <= offset)
        if offset < 8:
            with pytest.raises(ValueError, match="MCAP magic"):
                recover(torn)
            assert open_recording(torn).topics == []
            continue
        recording = open_recording(torn)
        assert recording.truncated
        got = recording.stream(STATE_TOPIC).messages if STATE_TOPIC in recording.topics else []
        assert [m.SerializeToString() for m in got] == payloads[:expected], offset
        if offset > 200:
            assert recording.metadata["hil.session"]["mode"] == "lockstep"
        result = recover(torn)
        assert result.messages == expected and not result.was_complete
        assert result.dropped_bytes == offset - result.readable_bytes
        with open(result.path_out, "rb") as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
            assert summary is not None and summary.statistics.message_count == expected
            assert [m.message.data for m in reader.iter_decoded_messages()] == payloads[:expected]
        assert not open_recording(result.path_out).truncated


def test_recover_of_a_complete_file_is_a_copy(tmp_path):
    full = tmp_path / "full.mcap"
    payloads = write_states(full, 30, flush_every=10)
    result = recover(full, tmp_path / "copy.mcap")
    assert result.was_complete and result.messages == 30 and result.dropped_bytes == 0
    assert [m.data for _, m, _ in read_all(result.path_out)] == payloads
    with pytest.raises(ValueError, match="equals path_in"):
        recover(full, full)


KILLED_WRITER = textwrap.dedent("""
    import sys
    from hil.messages import PlantState, make_header
    from hil.recording import McapRecorder

    now = [0.0]
    recorder = McapRecorder(sys.argv[1], flush_interval_s=0.1, clock=lambda: now[0])
    recorder.add_channel("hil/test/plant/state", PlantState)
    recorder.add_metadata("hil.session", {"config": "{}"})

    def write(i):
        payload = PlantState(header=make_header(i * 1e-3, i, "child", i), q=[0, 0, 0, i]).SerializeToString()
        recorder.write("hil/test/plant/state", payload, 1000 + i, 1000 + i, i)

    for i in range(500):
        write(i)
    now[0] = 0.1
    write(500)  # passes the flush interval: 501 messages reach the OS
    print("flushed 501", flush=True)
    for i in range(501, 900):
        write(i)  # left in the open chunk
    print("unflushed 399", flush=True)
    sys.stdin.read()  # wait to be killed
""")


def test_kill_9_loses_only_what_was_not_flushed(tmp_path):
    path = tmp_path / "killed.mcap"
    child = subprocess.Popen([sys.executable, "-c", KILLED_WRITER, str(path)], cwd=REPO,
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "flushed 501"
        assert child.stdout.readline().strip() == "unflushed 399"
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
        child.stdin.close()
        child.stdout.close()
    assert child.returncode == -signal.SIGKILL
    recording = open_recording(path)
    assert recording.truncated
    assert recording.metadata == {"hil.session": {"config": "{}"}}
    state = recording.stream(STATE_TOPIC)
    assert list(state["header.seq"]) == list(range(501))
    result = recover(path)
    assert (result.messages, result.schemas, result.channels, result.metadata) == (501, 1, 1, 1)
    with open(result.path_out, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_summary().statistics.message_count == 501
        assert [m.decoded_message.header.seq for m in reader.iter_decoded_messages()] == list(range(501))


# -- reader columns ------------------------------------------------------------------------------------
def test_stream_columns(tmp_path):
    path = tmp_path / "cols.mcap"
    count = 25
    with McapRecorder(path) as recorder:
        recorder.add_channel(STATE_TOPIC, PlantState)
        recorder.add_channel("hil/test/viz/pose", FrameTransform)
        for i in reversed(range(count)):  # arrive out of log-time order
            recorder.write(STATE_TOPIC, plant_state(i).SerializeToString(), T0_NS + 10 * i, T0_NS + i, i)
        pose = FrameTransform(child_frame_id="platform")
        pose.translation.z = 0.5
        pose.timestamp.FromNanoseconds(T0_NS)
        recorder.write("hil/test/viz/pose", pose.SerializeToString(), T0_NS, T0_NS)
    recording = open_recording(path)
    assert recording.topics == [STATE_TOPIC, "hil/test/viz/pose"]
    assert recording.channels[1].message_count == count
    state = recording.stream(STATE_TOPIC)
    assert len(state) == count
    np.testing.assert_array_equal(state.log_time_ns, T0_NS + 10 * np.arange(count))
    np.testing.assert_array_equal(state.publish_time_ns, T0_NS + np.arange(count))
    np.testing.assert_array_equal(state["sequence"], np.arange(count))
    assert state["header.t"].dtype == np.float64
    np.testing.assert_allclose(state["header.t"], np.arange(count) * 5e-4)
    assert state["header.seq"].dtype == np.uint64
    assert state["header.boot"] == ["boot-1"] * count
    assert state["q"].shape == (count, 4)
    np.testing.assert_allclose(state["q"][:, 3], 0.01 * np.arange(count))
    assert state["p_piston"].shape == (count, 3)
    np.testing.assert_allclose(state["heave"], 0.05 * np.arange(count))
    assert state["arm_state"][:2] == ["SAFE", "ARMED"]
    assert state["load_holding_open"].dtype == np.bool_
    assert list(state["load_holding_open"][:3]) == [False, True, False]
    assert "tool_global" in state.columns and "heave" in state
    with pytest.raises(KeyError, match="has no column 'nope'"):
        state["nope"]
    pose_stream = recording.stream("hil/test/viz/pose")
    np.testing.assert_allclose(pose_stream["translation.z"], [0.5])
    assert pose_stream["child_frame_id"] == ["platform"]
    assert pose_stream["timestamp.seconds"][0] == T0_NS // 10**9
    with pytest.raises(KeyError, match="no topic 'hil/none'"):
        recording.stream("hil/none")


def test_ragged_and_empty_columns(tmp_path):
    path = tmp_path / "ragged.mcap"
    with McapRecorder(path) as recorder:
        recorder.add_channel(STATE_TOPIC, PlantState)
        recorder.add_channel("hil/test/events", Event)
        for i, q in enumerate(([1.0, 2.0], [3.0], [])):
            recorder.write(STATE_TOPIC, PlantState(q=q).SerializeToString(), T0_NS + i, T0_NS + i)
    recording = open_recording(path)
    q = recording.stream(STATE_TOPIC)["q"]
    assert [list(row) for row in q] == [[1.0, 2.0], [3.0], []]
    events = recording.stream("hil/test/events")
    assert len(events) == 0 and events["header.t"].shape == (0,) and events["kind"] == []


def test_reader_uses_the_recorded_schema_when_it_differs(tmp_path):
    """An old recording (a field renamed since) decodes with the schema it carries."""
    fds = FileDescriptorSet()
    proto = fds.file.add(name="old/heave_hil.proto", package="heave_hil", syntax="proto3")
    message = proto.message_type.add(name="ValveCommand")
    message.field.add(name="u_old", number=2, type=1, label=3)  # TYPE_DOUBLE, LABEL_REPEATED
    path = tmp_path / "old.mcap"
    with open(path, "wb") as stream:
        from mcap.writer import Writer
        writer = Writer(stream)
        writer.start()
        schema_id = writer.register_schema("heave_hil.ValveCommand", "protobuf", fds.SerializeToString())
        channel_id = writer.register_channel("hil/old/controller/command", "protobuf", schema_id)
        writer.add_message(channel_id, T0_NS, ValveCommand(u=[0.1, 0.2, 0.3]).SerializeToString(), T0_NS)
        writer.finish()
    stream = open_recording(path).stream("hil/old/controller/command")
    np.testing.assert_allclose(stream["u_old"], [[0.1, 0.2, 0.3]])


def test_a_100k_message_stream_reads_back_whole(tmp_path):
    """Many chunks, every one verified on opening (its speed: benchmarks.sim_speed's metrics row)."""
    path = tmp_path / "big.mcap"
    payload = plant_state(1).SerializeToString()
    with McapRecorder(path) as recorder:
        recorder.add_channel(STATE_TOPIC, PlantState)
        for i in range(100_000):
            recorder.write(STATE_TOPIC, payload, T0_NS + i, T0_NS + i, i)
    rec = open_recording(path)
    state = rec.stream(STATE_TOPIC)
    assert state["q"].shape == (100_000, 4) and list(state["sequence"][:3]) == [0, 1, 2]
    assert rec.integrity.ok and rec.integrity.data_crc == "verified" and rec.integrity.summary_verified


from hypothesis import given, settings, strategies as st  # noqa: E402


@pytest.fixture(scope="module")
def flushed_file(tmp_path_factory):
    directory = tmp_path_factory.mktemp("prop")
    full = directory / "full.mcap"
    payloads = write_states(full, 120, flush_every=7)
    return directory, full.read_bytes(), payloads


@settings(max_examples=40, deadline=None)
@given(fraction=st.floats(min_value=0.0, max_value=1.0))
def test_any_truncation_reads_a_prefix(flushed_file, fraction):
    directory, data, payloads = flushed_file
    offset = int(fraction * len(data))
    torn = directory / "torn.mcap"
    torn.write_bytes(data[:offset])
    recording = open_recording(torn)
    assert recording.truncated == (offset < len(data))
    got = recording.stream(STATE_TOPIC).messages if STATE_TOPIC in recording.topics else []
    assert [m.SerializeToString() for m in got] == payloads[: len(got)]
    if offset >= 8:
        assert recover(torn, directory / "out.mcap").messages == len(got)
