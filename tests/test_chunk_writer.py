"""ChunkWriter against mcap's own Writer (same bytes) and the independent reader (same messages)."""
from __future__ import annotations

import io

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.records import MessageIndex
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from hil.recording.chunk_writer import ChunkWriter

LIBRARY = "heave-hil-test"
MCAP_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "": CompressionType.NONE}

# One operation of a recording session: a message on channel index i, a flush, or a new channel.
message = st.tuples(st.just("message"), st.integers(0, 3), st.integers(0, 2**64 - 1), st.integers(0, 2**64 - 1),
                    st.integers(0, 2**32 - 1), st.binary(max_size=300))
operations = st.lists(st.one_of(message, st.just(("flush",)), st.just(("channel",))), max_size=80)


def play(writer, ops, *, finish: bool = True) -> list[tuple[int, int, int, int, bytes]]:
    """Run ops on a writer with the mcap Writer's API; returns the messages as (channel, seq, log, pub, data)."""
    writer.start(profile="p", library=LIBRARY)
    schema = writer.register_schema(name="s", encoding="protobuf", data=b"\x01\x02")
    channels = [writer.register_channel(topic="t0", message_encoding="protobuf", schema_id=schema, metadata={"a": "b"})]
    written = []
    for op in ops:
        if op[0] == "channel":
            channels.append(writer.register_channel(topic=f"t{len(channels)}", message_encoding="protobuf",
                                                    schema_id=schema))
        elif op[0] == "flush":
            writer.flush()
        else:
            _, i, log_ns, pub_ns, seq, data = op
            cid = channels[i % len(channels)]
            writer.add_message(channel_id=cid, log_time=log_ns, data=data, publish_time=pub_ns, sequence=seq)
            written.append((cid, seq, log_ns, pub_ns, data))
    writer.flush()
    writer.add_metadata("m", {"k": "v"})
    writer.add_attachment(create_time=1, log_time=2, name="a.txt", media_type="text/plain", data=b"hello")
    if finish:
        writer.finish()
    return written


def both(ops, chunk_size: int, compression: str) -> tuple[bytes, bytes, list]:
    ours, theirs = io.BytesIO(), io.BytesIO()
    written = play(ChunkWriter(ours, chunk_size=chunk_size, compression=compression), ops)
    play(Writer(theirs, chunk_size=chunk_size, compression=MCAP_COMPRESSION[compression], enable_data_crcs=True), ops)
    return ours.getvalue(), theirs.getvalue(), written


@settings(max_examples=60, deadline=None)
@given(ops=operations, chunk_size=st.sampled_from([64, 700, 1 << 20]), compression=st.sampled_from(["zstd", "lz4", ""]))
def test_same_bytes_as_mcaps_writer(ops, chunk_size, compression):
    ours, theirs, _ = both(ops, chunk_size, compression)
    assert ours == theirs


@settings(max_examples=40, deadline=None)
@given(ops=operations, chunk_size=st.sampled_from([64, 1 << 20]))
def test_independent_reader_reads_every_message_back(ops, chunk_size):
    ours, _, written = both(ops, chunk_size, "zstd")
    reader = make_reader(io.BytesIO(ours))
    got = [(m.channel_id, m.sequence, m.log_time, m.publish_time, m.data)
           for _, _, m in reader.iter_messages(log_time_order=False)]
    assert sorted(got) == sorted(written)
    summary = reader.get_summary()
    assert summary.statistics.message_count == len(written)
    assert sum(summary.statistics.channel_message_counts.values()) == len(written)
    assert [m.name for m in reader.iter_metadata()] == ["m"]
    assert [a.data for a in reader.iter_attachments()] == [b"hello"]


def test_message_indexes_point_at_their_messages():
    ops = [("message", i % 3, 10_000 - i, i, i, bytes([i % 256]) * (i % 50)) for i in range(400)]
    ops[100:100] = [("channel",)]
    data, _, _ = both(ops, 900, "zstd")
    chunks, checked = [], 0
    for record in StreamReader(io.BytesIO(data), skip_magic=False, emit_chunks=True).records:
        if type(record).__name__ == "Chunk":
            import zstandard
            chunks.append(zstandard.decompress(record.data, max_output_size=record.uncompressed_size))
        elif isinstance(record, MessageIndex):
            body = chunks[-1]
            for log_ns, offset in record.records:
                assert body[offset] == 0x05  # a Message record starts there
                assert int.from_bytes(body[offset + 9:offset + 11], "little") == record.channel_id
                assert int.from_bytes(body[offset + 15:offset + 23], "little") == log_ns
                checked += 1
    assert checked == 400


def test_crcs_validate_and_a_torn_file_streams_up_to_its_last_flush():
    ops = [("message", 0, i, i, i, b"x" * 20) for i in range(50)] + [("flush",)] + \
          [("message", 0, 100 + i, 0, 0, b"y" * 20) for i in range(10)]
    out = io.BytesIO()
    writer = ChunkWriter(out, compression="zstd")
    play(writer, ops[:51], finish=False)  # flushed after 50 messages, then "killed" before finish
    torn = out.getvalue()
    seen = 0
    try:
        for record in StreamReader(io.BytesIO(torn), validate_crcs=True).records:
            seen += type(record).__name__ == "Message"
    except Exception:  # the torn end: what matters is everything before it
        pass
    assert seen == 50
    full, _, _ = both(ops, 1 << 20, "zstd")
    assert sum(type(r).__name__ == "Message" for r in StreamReader(io.BytesIO(full), validate_crcs=True).records) == 60


def test_bad_fields_raise_before_anything_is_appended():
    out = io.BytesIO()
    writer = ChunkWriter(out)
    writer.start()
    cid = writer.register_channel(topic="t", message_encoding="protobuf",
                                  schema_id=writer.register_schema(name="s", encoding="protobuf", data=b""))
    for bad in ({"log_time": -1}, {"publish_time": 2**64}, {"sequence": 2**32}, {"channel_id": 99}):
        fields = {"channel_id": cid, "log_time": 1, "publish_time": 1, "sequence": 0, **bad}
        with pytest.raises(Exception):
            writer.add_message(data=b"d", **fields)
    writer.add_message(channel_id=cid, log_time=5, data=b"ok", publish_time=5)
    writer.finish()
    messages = [m for _, _, m in make_reader(io.BytesIO(out.getvalue())).iter_messages()]
    assert [(m.log_time, m.data) for m in messages] == [(5, b"ok")]


def test_unknown_compression_is_named():
    with pytest.raises(ValueError, match="brotli"):
        ChunkWriter(io.BytesIO(), compression="brotli")
