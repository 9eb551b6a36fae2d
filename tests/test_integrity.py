"""Damaged recordings: reading passes on no damaged message and every intact chunk's messages, says what
was lost per stream, and recovery keeps exactly that (hil.recording.integrity, reader, recover).

Damage is drawn by Hypothesis (flipped bytes, truncation, zeroed ranges, a duplicated chunk, a chunk of
another file spliced in) over recordings of several shapes (compressions, chunk sizes, complete or torn).
"""
from __future__ import annotations

import io
import json

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from hil.messages import PlantState, file_descriptor_set, make_header
from hil.recording.chunk_writer import ChunkWriter
from hil.recording.integrity import verify
from hil.recording.reader import _chunk_messages, open_recording
from hil.recording.integrity import chunk_records
from hil.recording.recover import METADATA_NAME, recover

TOPICS = ("hil/s/plant/state", "hil/s/plant/measurement", "hil/s/events")


def build(n: int, *, chunk_size: int, compression: str, finish: bool, salt: int = 0) -> bytes:
    """A recording of n messages over three channels, every payload distinct (salt: another file's)."""
    out = io.BytesIO()
    w = ChunkWriter(out, chunk_size=chunk_size, compression=compression)
    w.start(profile="heave-hil", library="test")
    schema = w.register_schema("heave_hil.PlantState", "protobuf", file_descriptor_set(PlantState))
    channels = [w.register_channel(t, "protobuf", schema) for t in TOPICS]
    w.add_metadata("hil.session", {"mode": "lockstep"})
    t0_ns = 1_000_000 + salt * 3_600_000_000_000  # another file: another session, an hour later per salt
    for i in range(n):
        msg = PlantState(header=make_header(i * 0.002, i, f"boot{salt}", t0_ns + i * 1000), q=[i, salt, 0.5, -i])
        w.add_message(channels[i % 3], t0_ns + i * 1000, msg.SerializeToString(), t0_ns + i * 1000, i)
        if i % 37 == 36:
            w.flush()
    if finish:
        w.add_metadata("hil.sync", {"loss": "{}"})
        w.finish()
    else:
        w.flush()
    return out.getvalue()


def chunks_of(data: bytes) -> list[tuple[int, int, list[tuple]]]:
    """(offset, length, messages) of each chunk of an undamaged file; messages as (channel, log, payload)."""
    out = []
    for span in verify(data).chunks:
        records = chunk_records(data, span.offset, span.length)
        out.append((span.offset, span.length, [(c, log, bytes(d)) for c, _s, log, _p, d in _chunk_messages(records, None)]))
    return out


SHAPES = [dict(chunk_size=600, compression="zstd", finish=True), dict(chunk_size=2000, compression="lz4", finish=True),
          dict(chunk_size=900, compression="", finish=True), dict(chunk_size=700, compression="zstd", finish=False)]
ORIGINALS = {i: build(300, **shape) for i, shape in enumerate(SHAPES)}
FOREIGN = build(120, chunk_size=600, compression="zstd", finish=True, salt=7)


def read_out(path) -> list[tuple]:
    rec = open_recording(path)
    topic_to_channel = {t: TOPICS.index(t) + 1 for t in TOPICS}
    return [(topic_to_channel[m.topic], m.log_time_ns, m.data) for m in rec.raw_messages()]


class Damaged(bytes):
    """Damaged file bytes that print as what was done to them (Hypothesis shows the draw)."""

    what = ""

    def __repr__(self) -> str:
        return f"<{len(self)} B: {self.what}>"


def damaged_bytes(data: bytes, what: str) -> Damaged:
    out = Damaged(data)
    out.what = what
    return out


@st.composite
def damage(draw, data: bytes):
    """(damaged bytes, intact(offset, length) -> bool, what) for one kind of damage."""
    damaged, intact, what = draw(_damage(data))
    return damaged_bytes(damaged, what), intact, what


@st.composite
def _damage(draw, data: bytes):
    kind = draw(st.sampled_from(["flip", "truncate", "zero", "duplicate", "splice"]))
    n = len(data)
    if kind == "flip":
        where = draw(st.lists(st.integers(8, n - 1), min_size=1, max_size=4, unique=True))
        out = bytearray(data)
        for p in where:
            out[p] ^= draw(st.integers(1, 255))
        return bytes(out), (lambda o, ln: not any(o <= p < o + ln for p in where)), f"flip {where}"
    if kind == "truncate":
        cut = draw(st.integers(8, n - 1))
        return data[:cut], (lambda o, ln: o + ln <= cut), f"truncate at {cut}"
    if kind == "zero":
        a = draw(st.integers(8, n - 2))
        b = draw(st.integers(a + 1, min(n, a + 400)))
        out = data[:a] + bytes(b - a) + data[b:]
        return out, (lambda o, ln: o + ln <= a or o >= b), f"zero {a}..{b}"
    spans = chunks_of(data)
    if kind == "duplicate":
        i = draw(st.integers(0, len(spans) - 1))
        j = draw(st.integers(0, len(spans) - 1))
        o, ln, _ = spans[i]
        at = spans[j][0]
        return data[:at] + data[o:o + ln] + data[at:], (lambda o, ln: True), f"chunk {i} copied before chunk {j}"
    foreign = chunks_of(FOREIGN)
    fo, fl, _ = foreign[draw(st.integers(0, len(foreign) - 1))]
    at = spans[draw(st.integers(0, len(spans) - 1))][0]
    return data[:at] + FOREIGN[fo:fo + fl] + data[at:], (lambda o, ln: True), f"foreign chunk before {at}"


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_no_damaged_message_comes_out_and_every_intact_chunks_messages_do(tmp_path, data):
    shape = data.draw(st.sampled_from(sorted(ORIGINALS)))
    original = ORIGINALS[shape]
    damaged, intact, what = data.draw(damage(original))
    path = tmp_path / "d.mcap"
    path.write_bytes(damaged)
    rec = open_recording(path)
    got = read_out(path)
    spans = chunks_of(original)
    everything = [m for _, _, msgs in spans for m in msgs]
    # Nothing that was not written comes out, nothing twice.
    assert len(got) == len(set(got)) and set(got) <= set(everything), what
    # Every intact chunk's messages come out, wherever the channel's definition survived: in an intact
    # first chunk (ours write definitions there) or in a summary that verified.
    defined = intact(*spans[0][:2]) or rec.integrity.summary_verified
    expected = [m for o, ln, msgs in spans if intact(o, ln) for m in msgs] if defined else []
    assert set(expected) <= set(got), (what, rec.integrity.damage)
    # What is missing is stated: a damaged file says so, with a line for what it lost.
    if set(got) != set(everything):
        assert rec.integrity.damage and rec.damage_lines(), what
        assert rec.damaged or rec.truncated, what
    # Recovery keeps exactly what reading gives, and states what it dropped.
    if rec.integrity.damage and rec.integrity.damage[0].reason.startswith("no MCAP magic"):
        return
    result = recover(path, tmp_path / "r.mcap")
    assert read_out(result.path_out) == got, what
    fixed = open_recording(result.path_out)
    assert not fixed.damaged and not fixed.truncated
    if result.dropped:
        assert json.loads(fixed.metadata[METADATA_NAME]["dropped"]) == list(result.dropped)


def test_flipped_bytes_in_a_chunk_lose_that_chunk_only_and_say_how_many_of_which_stream(tmp_path):
    data = ORIGINALS[0]
    spans = chunks_of(data)
    o, ln, msgs = spans[3]
    damaged = bytearray(data)
    damaged[o + ln - 5] ^= 0x40  # inside its compressed records
    path = tmp_path / "d.mcap"
    path.write_bytes(bytes(damaged))
    rec = open_recording(path)
    assert rec.damaged and not rec.truncated
    assert set(read_out(path)) == {m for k, (_, _, ms) in enumerate(spans) if k != 3 for m in ms}
    per_topic = {loss.topic: loss.count for loss in rec.losses}
    expected = {TOPICS[c - 1]: sum(1 for m in msgs if m[0] == c) for c in (1, 2, 3)}
    assert per_topic == {t: n for t, n in expected.items() if n}, rec.losses
    lines = rec.damage_lines()
    assert any("chunk" in line and "lost between log time" in line for line in lines), lines
    # The independent reader, told to check CRCs, agrees that the file is damaged.
    with open(path, "rb") as stream, pytest.raises(Exception):
        list(make_reader(stream, validate_crcs=True).iter_messages())


def test_a_torn_file_is_truncated_not_damaged(tmp_path):
    data = ORIGINALS[3]
    path = tmp_path / "t.mcap"
    path.write_bytes(data[: len(data) - 50])
    rec = open_recording(path)
    assert rec.truncated and not rec.damaged
    assert rec.read_error.startswith("torn: ")


def test_changed_metadata_fails_the_data_crc(tmp_path):
    """Metadata has no CRC of its own: the data-end CRC is what catches a changed value."""
    data = ORIGINALS[0]
    at = data.index(b"lockstep")
    path = tmp_path / "m.mcap"
    path.write_bytes(data[:at] + b"LOCKSTEP" + data[at + 8:])
    rec = open_recording(path)
    assert rec.integrity.data_crc == "mismatch" and rec.damaged
    assert any("data-end CRC" in line for line in rec.damage_lines())
