"""Read a recording back as named numpy columns, checking everything the file lets us check.

Opening walks the file once through hil.recording.integrity: every chunk's CRC, decompression,
record framing and opcodes, the summary's CRC, the data-end CRC. Only what verifies is read; a
damaged chunk is skipped, never passed on, and what it held is stated per stream in ``losses``.
Schema, channel, metadata and attachment records are parsed with the ``mcap`` package's record
classes. Message payloads are decoded with our generated classes when the recorded schema is ours,
else with a class built from the recorded FileDescriptorSet (``mcap_protobuf``'s DecoderFactory).

    rec = open_recording("session.mcap")
    state = rec.stream("hil/demo/plant/state")
    t, q, heave = state["header.t"], state["q"], state["heave"]   # (n,), (n, 4), (n,)

A file torn by ``kill -9`` (no summary) is read up to its last complete record and
``Recording.truncated`` is True; ``hil.recording.recover`` rewrites it as a complete file, and a
damaged one with every intact chunk's messages (``Recording.damaged``, ``damage_lines()``).
Messages of a stream are in log-time order (stable, so file order breaks ties).
"""

from __future__ import annotations

import dataclasses
import io
import itertools
import mmap
import os
import struct
from operator import attrgetter
from typing import Any, Iterator

import numpy as np
from google.protobuf.descriptor import Descriptor, FieldDescriptor
from google.protobuf.message import DecodeError, Message
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Metadata, Schema
from mcap_protobuf.decoder import DecoderFactory

from hil.messages import UnknownMessageType, file_descriptor_set, message_class_by_name
from hil.recording.integrity import MAGIC as MCAP_MAGIC
from hil.recording.integrity import FOOTER_SIZE, ChunkSpan, Integrity, chunk_records, verify

_MAX_NESTING = 4  # flatten nested messages this deep ("a.b.c.d"); deeper stays objects

_NUMPY_DTYPE = {
    FieldDescriptor.CPPTYPE_DOUBLE: np.float64,
    FieldDescriptor.CPPTYPE_FLOAT: np.float64,
    FieldDescriptor.CPPTYPE_INT32: np.int64,
    FieldDescriptor.CPPTYPE_INT64: np.int64,
    FieldDescriptor.CPPTYPE_UINT32: np.uint64,
    FieldDescriptor.CPPTYPE_UINT64: np.uint64,
    FieldDescriptor.CPPTYPE_BOOL: np.bool_,
    FieldDescriptor.CPPTYPE_ENUM: np.int64,
}


@dataclasses.dataclass(frozen=True)
class ChannelInfo:
    """One MCAP channel: its topic (the Zenoh key expression) and schema."""

    id: int
    topic: str
    schema_name: str
    message_encoding: str
    message_count: int
    metadata: dict[str, str]


@dataclasses.dataclass(frozen=True, slots=True)
class RawMessage:
    """One recorded message as written: its topic, MCAP sequence and times, and payload bytes."""

    topic: str
    sequence: int
    log_time_ns: int
    publish_time_ns: int
    data: bytes


@dataclasses.dataclass(frozen=True)
class AttachmentInfo:
    name: str
    media_type: str
    log_time_ns: int
    create_time_ns: int
    data: bytes


class Stream:
    """The messages of one topic as named columns.

    ``stream["header.t"]`` (n,) float, ``stream["q"]`` (n, 4) float, ``stream["arm_state"]``
    list of str; ``log_time_ns``, ``publish_time_ns``, ``sequence`` are int64 arrays.
    Nested message fields are flattened with dots; a repeated field whose length varies
    between messages is a list of 1-D arrays; repeated messages are lists of lists.
    Columns are built on first access and cached.
    """

    def __init__(
        self,
        topic: str,
        message_class: type[Message],
        messages: list[Message],
        log_time_ns: np.ndarray,
        publish_time_ns: np.ndarray,
        sequence: np.ndarray,
        undecodable: int = 0,
    ) -> None:
        self.topic = topic
        self.message_class = message_class
        self.schema_name = message_class.DESCRIPTOR.full_name
        self.messages = messages
        self.log_time_ns = log_time_ns
        self.publish_time_ns = publish_time_ns
        self.sequence = sequence
        self.undecodable = undecodable  # messages whose payload did not parse (skipped)
        self._fields = _field_table(message_class.DESCRIPTOR)
        self._cache: dict[str, Any] = {}

    def __len__(self) -> int:
        return len(self.messages)

    def __iter__(self) -> Iterator[Message]:
        return iter(self.messages)

    def __contains__(self, name: object) -> bool:
        return name in self._fields or name in ("log_time_ns", "publish_time_ns", "sequence")

    @property
    def columns(self) -> tuple[str, ...]:
        """Every column name this stream offers."""
        return ("log_time_ns", "publish_time_ns", "sequence") + tuple(self._fields)

    def __getitem__(self, name: str) -> Any:
        if name in ("log_time_ns", "publish_time_ns", "sequence"):
            return getattr(self, name)
        cached = self._cache.get(name)
        if cached is not None:
            return cached
        field = self._fields.get(name)
        if field is None:
            raise KeyError(
                f"{self.topic} ({self.schema_name}) has no column {name!r}; columns: {', '.join(self.columns)}"
            )
        column = _build_column(self.messages, name, field)
        self._cache[name] = column
        return column

    def by_header_time(self) -> Stream:
        """This stream in session-time order (``header.t``, stable): the order it was published in. The file's
        order is arrival: a sample recovered from its publisher's cache is written after newer ones. Itself when
        already in order or without a header."""
        if "header.t" not in self._fields or len(self) < 2:
            return self
        t = np.asarray(self["header.t"], dtype=np.float64)
        if not np.any(np.diff(t) < 0):
            return self
        cached = self._cache.get("@by_header_time")
        if cached is None:
            order = np.argsort(t, kind="stable")
            cached = Stream(self.topic, self.message_class, [self.messages[i] for i in order], self.log_time_ns[order],
                            self.publish_time_ns[order], self.sequence[order], self.undecodable)
            self._cache["@by_header_time"] = cached
        return cached

    def __repr__(self) -> str:
        return f"Stream({self.topic!r}, {self.schema_name}, {len(self)} messages)"


@dataclasses.dataclass(frozen=True)
class StreamLoss:
    """Messages of one stream (or of streams unknown) that a damaged part of the file held: not read."""

    topic: str | None  # None: the damaged range's streams are not known
    count: int | None  # None: not known
    first_log_ns: int | None  # their log times, where known
    last_log_ns: int | None
    reason: str


class Recording:
    """An MCAP recording opened for review (see :func:`open_recording`).

    Opening verifies the whole file (hil.recording.integrity): only chunks that verify are read, and
    what the others held is in ``losses`` (per stream, with counts and log-time ranges where the file
    still says them) and ``integrity``; ``damaged`` is True when anything but a torn tail was found.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = os.fspath(path)
        self.metadata: dict[str, dict[str, str]] = {}
        self.attachments: list[AttachmentInfo] = []
        self.channels: dict[int, ChannelInfo] = {}
        self._schemas: dict[int, Schema] = {}
        self._mcap_channels: dict[int, Channel] = {}
        self._streams: dict[str, Stream] = {}
        with open(self.path, "rb") as stream:
            size = os.fstat(stream.fileno()).st_size
            self._data = mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ) if size else b""
        self.integrity: Integrity = verify(self._data)
        self.truncated = self.integrity.torn or not self.integrity.chunks and size < len(MCAP_MAGIC) * 2
        self._sources = sorted([(c.offset, c) for c in self.integrity.chunks]
                               + [(r.offset, r) for r in self.integrity.records if r.opcode == Opcode.MESSAGE],
                               key=lambda item: item[0])
        self._load()
        self.losses: list[StreamLoss] = self._losses()
        torn = [d.reason for d in self.integrity.damage if d.reason.startswith("torn")]
        self.read_error = "; ".join(torn + [line for line in self.integrity.problems() if "torn" not in line])

    # -- public ---------------------------------------------------------------------------
    @property
    def topics(self) -> list[str]:
        """Topics in channel order (each topic once)."""
        return list(dict.fromkeys(channel.topic for channel in self.channels.values()))

    @property
    def message_count(self) -> int:
        return sum(channel.message_count for channel in self.channels.values())

    @property
    def damaged(self) -> bool:
        """Something other than a torn tail did not verify (its messages were not read)."""
        return any(not d.reason.startswith("torn") for d in self.integrity.damage) or (
            self.integrity.data_crc == "mismatch" or self.integrity.summary.startswith("damaged")
            or any(loss.reason.startswith("definition") for loss in self.losses))

    def damage_lines(self, t_of_log_ns=None) -> list[str]:
        """One line per stream loss (t_of_log_ns: log ns -> session s, for times in session time)."""
        def when(loss: StreamLoss) -> str:
            if loss.first_log_ns is None:
                return ""
            a, b = loss.first_log_ns, loss.last_log_ns if loss.last_log_ns is not None else loss.first_log_ns
            if t_of_log_ns is not None:
                return f" between t = {t_of_log_ns(a):.3f} s and t = {t_of_log_ns(b):.3f} s"
            return f" between log time {a} and {b} ns"

        lines = []
        for loss in self.losses:
            what = f"{loss.count} messages" if loss.count is not None else "messages (how many is not known)"
            lines.append(f"{loss.topic or 'unknown streams'}: {what} lost{when(loss)}: {loss.reason}")
        if self.integrity.summary.startswith("damaged"):
            lines.append(f"the summary is {self.integrity.summary}")
        if self.integrity.data_crc == "mismatch":
            lines.append(self.integrity.data_crc_line())
        return lines

    def stream(self, topic: str) -> Stream:
        """All messages of ``topic`` decoded, as columns (cached)."""
        cached = self._streams.get(topic)
        if cached is not None:
            return cached
        channel_ids = [cid for cid, info in self.channels.items() if info.topic == topic]
        if not channel_ids:
            raise KeyError(f"{self.path} has no topic {topic!r}; topics: {self.topics}")
        schema_names = {self.channels[cid].schema_name for cid in channel_ids}
        if len(schema_names) != 1:
            raise ValueError(f"topic {topic!r} has channels of several schemas: {sorted(schema_names)}")
        decoders = {cid: self._message_class(cid) for cid in channel_ids}
        messages: list[Message] = []
        log_times: list[int] = []
        publish_times: list[int] = []
        sequences: list[int] = []
        undecodable = 0
        for channel_id, sequence_number, log_time, publish_time, data in self._iter_raw(set(decoders)):
            try:
                decoded = decoders[channel_id].FromString(data)
            except DecodeError:
                undecodable += 1
                continue
            messages.append(decoded)
            log_times.append(log_time)
            publish_times.append(publish_time)
            sequences.append(sequence_number)
        log_time_ns = np.array(log_times, dtype=np.int64)
        publish_time_ns = np.array(publish_times, dtype=np.int64)
        sequence = np.array(sequences, dtype=np.int64)
        if log_time_ns.size > 1 and np.any(np.diff(log_time_ns) < 0):
            order = np.argsort(log_time_ns, kind="stable")
            messages = [messages[i] for i in order]
            log_time_ns, publish_time_ns, sequence = log_time_ns[order], publish_time_ns[order], sequence[order]
        result = Stream(topic, decoders[channel_ids[0]], messages, log_time_ns, publish_time_ns,
                        sequence, undecodable)
        self._streams[topic] = result
        return result

    def raw_messages(self, topics: list[str] | None = None) -> Iterator[RawMessage]:
        """Every message of ``topics`` (None: all) undecoded, in file order (the recorder's
        arrival order), from the verified chunks only: what a replay republishes."""
        wanted = {cid for cid, info in self.channels.items() if topics is None or info.topic in topics}
        for channel_id, sequence, log_time, publish_time, data in self._iter_raw(wanted):
            yield RawMessage(self.channels[channel_id].topic, sequence, log_time, publish_time, bytes(data))

    def __repr__(self) -> str:
        state = "truncated" if self.truncated else "complete"
        state += ", damaged" if self.damaged else ""
        return f"Recording({self.path!r}, {state}, {len(self.channels)} channels, {self.message_count} messages)"

    # -- loading ----------------------------------------------------------------------------
    def _load(self) -> None:
        """Schemas, channels, metadata and attachments from what verified; counts from the chunks."""
        definitions = [(op, body) for c in self.integrity.chunks for op, body in c.definitions]
        definitions += [(r.opcode, r.body) for r in self.integrity.records]
        definitions += self._summary_definitions()
        channels: list[Channel] = []
        for opcode, body in definitions:
            record_stream = ReadDataStream(io.BytesIO(body))
            if opcode == Opcode.SCHEMA:
                record = Schema.read(record_stream)
                self._schemas.setdefault(record.id, record)
            elif opcode == Opcode.CHANNEL:
                record = Channel.read(record_stream)
                if record.id not in self._mcap_channels:
                    self._mcap_channels[record.id] = record
                    channels.append(record)
            elif opcode == Opcode.METADATA:
                record = Metadata.read(record_stream)
                self.metadata[record.name] = dict(record.metadata)
            elif opcode == Opcode.ATTACHMENT:
                self._add_attachment(Attachment.read(record_stream))
        counts: dict[int, int] = {}
        for chunk in self.integrity.chunks:
            for cid, n in chunk.channel_counts.items():
                counts[cid] = counts.get(cid, 0) + n
        for r in self.integrity.records:
            if r.opcode == Opcode.MESSAGE:
                cid = struct.unpack_from("<H", r.body, 0)[0]
                counts[cid] = counts.get(cid, 0) + 1
        self._read_counts = counts
        for channel in sorted(channels, key=lambda c: c.id):
            self._add_channel(channel, counts.get(channel.id, 0))

    def _summary_definitions(self) -> list[tuple[int, bytes]]:
        """The summary's schema and channel records, where its CRC verified (they repeat the chunks')."""
        if self.integrity.summary_at is None:
            return []
        out, pos, end = [], self.integrity.summary_at, len(self._data) - len(MCAP_MAGIC) - FOOTER_SIZE  # up to the footer
        while pos + 9 <= end:
            opcode, length = _RECORD_PREFIX.unpack_from(self._data, pos)
            if opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
                out.append((opcode, bytes(self._data[pos + 9: pos + 9 + length])))
            pos += 9 + length
        return out

    def _losses(self) -> list[StreamLoss]:
        topic_of = {cid: info.topic for cid, info in self.channels.items()}
        out: list[StreamLoss] = []
        for d in self.integrity.damage:
            if d.lost:
                for lost in d.lost:
                    out.append(StreamLoss(topic_of.get(lost.channel_id, f"channel {lost.channel_id}"), lost.count,
                                          lost.first_ns, lost.last_ns, d.reason))
            elif not d.intact:  # (an intact chunk dropped as not this file's loses nothing of it)
                out.append(StreamLoss(None, None, d.start_ns, d.end_ns, d.reason))
        counts = self.integrity.summary_channel_counts
        if counts is not None:  # the verified statistics say exactly how many of each channel are missing
            stated: dict[str, int | None] = {}
            for loss in out:
                if loss.topic is not None:
                    stated[loss.topic] = None if loss.count is None or stated.get(loss.topic, 0) is None else (
                        stated.get(loss.topic, 0) + loss.count)
            for cid, total in sorted(counts.items()):
                missing = total - self._read_counts.get(cid, 0)
                topic = topic_of.get(cid, f"channel {cid}")
                if missing > 0 and stated.get(topic) != missing:
                    out.append(StreamLoss(topic, missing, None, None,
                                          "missing by the file's statistics (in ranges stated above where known)"))
        for cid, n in sorted(self._read_counts.items()):
            if cid not in self.channels:  # its definition was in a damaged chunk: unreadable
                out.append(StreamLoss(f"channel {cid}", n, None, None,
                                      "definition lost with a damaged chunk: its messages cannot be decoded"))
        return out

    def _add_channel(self, channel: Channel, count: int) -> None:
        schema = self._schemas.get(channel.schema_id)
        self._mcap_channels[channel.id] = channel
        self.channels[channel.id] = ChannelInfo(
            id=channel.id,
            topic=channel.topic,
            schema_name=schema.name if schema else "",
            message_encoding=channel.message_encoding,
            message_count=count,
            metadata=dict(channel.metadata),
        )

    def _add_attachment(self, record: Attachment) -> None:
        self.attachments.append(AttachmentInfo(
            name=record.name, media_type=record.media_type, log_time_ns=record.log_time,
            create_time_ns=record.create_time, data=bytes(record.data),
        ))

    def _iter_raw(self, channel_ids: set[int]) -> Iterator[tuple[int, int, int, int, bytes]]:
        """(channel_id, sequence, log_time, publish_time, data) of those channels, in file order,
        from the chunks (and unchunked messages) that verified on opening; each chunk's CRC is
        checked again as it is decompressed. Contents are split here with struct (mcap's
        per-field reads cost ~7 us a message)."""
        for _, source in self._sources:
            if isinstance(source, ChunkSpan):
                yield from _chunk_messages(chunk_records(self._data, source.offset, source.length), channel_ids)
            else:
                channel_id, sequence, log_time, publish_time = _MESSAGE_FIXED.unpack_from(source.body, 0)
                if channel_id in channel_ids:
                    yield channel_id, sequence, log_time, publish_time, source.body[22:]

    def _message_class(self, channel_id: int) -> type[Message]:
        """Our generated class if the recorded schema is ours, else one built from it."""
        channel = self._mcap_channels[channel_id]
        schema = self._schemas.get(channel.schema_id)
        if schema is None or schema.encoding != "protobuf" or channel.message_encoding != "protobuf":
            raise ValueError(f"channel {channel.topic!r} is not protobuf-encoded with a schema")
        try:
            generated = message_class_by_name(schema.name)
            if file_descriptor_set(generated) == schema.data:
                return generated
        except UnknownMessageType:
            pass
        # The recorded schema differs from (or is unknown to) this version: trust the file.
        decoder = DecoderFactory().decoder_for("protobuf", schema)
        assert decoder is not None
        return type(decoder(b""))


def open_recording(path: str | os.PathLike[str]) -> Recording:
    """Open an MCAP recording; a torn file is read up to its tear (``.truncated``)."""
    return Recording(path)


# -- columns -----------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class _Field:
    descriptor: FieldDescriptor
    getter: Any  # attrgetter of the dotted path


_MESSAGE_OPCODE = 0x05
_RECORD_PREFIX = struct.Struct("<BQ")
_MESSAGE_FIXED = struct.Struct("<HIQQ")  # channel_id, sequence, log_time, publish_time


def _chunk_messages(data: bytes, channel_ids: set[int] | None) -> Iterator[tuple[int, int, int, int, bytes]]:
    """Messages of ``channel_ids`` (None: all) in a chunk's verified uncompressed records."""
    unpack_prefix = _RECORD_PREFIX.unpack_from
    unpack_message = _MESSAGE_FIXED.unpack_from
    position, size = 0, len(data)
    while position + 9 <= size:
        opcode, length = unpack_prefix(data, position)
        body = position + 9
        position = body + length
        if opcode == _MESSAGE_OPCODE:
            channel_id, sequence, log_time, publish_time = unpack_message(data, body)
            if channel_ids is None or channel_id in channel_ids:
                yield channel_id, sequence, log_time, publish_time, data[body + 22 : position]


def _field_table(descriptor: Descriptor, prefix: str = "", depth: int = 0) -> dict[str, _Field]:
    table: dict[str, _Field] = {}
    for field in descriptor.fields:
        name = prefix + field.name
        if (field.cpp_type == FieldDescriptor.CPPTYPE_MESSAGE and not field.is_repeated
                and depth < _MAX_NESTING):
            table.update(_field_table(field.message_type, name + ".", depth + 1))
        else:
            table[name] = _Field(field, attrgetter(name))
    return table


def _build_column(messages: list[Message], name: str, field: _Field) -> Any:
    descriptor, getter = field.descriptor, field.getter
    dtype = _NUMPY_DTYPE.get(descriptor.cpp_type)
    count = len(messages)
    if not descriptor.is_repeated:
        if dtype is None:  # strings, bytes, too-deep messages
            return [getter(m) for m in messages]
        return np.fromiter(map(getter, messages), dtype=dtype, count=count)
    if dtype is None:  # repeated strings / messages
        return [list(getter(m)) for m in messages]
    values = [getter(m) for m in messages]
    lengths = np.fromiter(map(len, values), dtype=np.int64, count=count)
    if count == 0:
        return np.zeros((0, 0), dtype=dtype)
    flat = np.fromiter(itertools.chain.from_iterable(values), dtype=dtype, count=int(lengths.sum()))
    if np.all(lengths == lengths[0]):
        return flat.reshape(count, int(lengths[0]))
    return np.split(flat, np.cumsum(lengths)[:-1])
