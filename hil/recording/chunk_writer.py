"""ChunkWriter: an MCAP writer whose message path is one struct pack and two buffer appends.

mcap's own ``Writer.add_message`` builds a ``Message`` dataclass, writes it field by field
through a BytesIO and keeps per-message index tuples: 4-8 us per message, the largest single
cost of the recorder at 65 000 messages/s. Here a Message record is packed in one call into
the open chunk (a bytearray) and indexed in a per-channel ``array('Q')``; everything else
(header, schemas, channels, chunks, message indexes, metadata, attachments, the summary and
the footer) is serialised with mcap's own record classes, so the layout is the library's and
files read back with the independent reader, indexed or streamed.

Same file shape as mcap's Writer with its defaults and data CRCs on (byte for byte,
tests/test_chunk_writer.py): chunked, every index, schemas and channels written into the chunk they
first appear in (a torn file still has them before its messages) and repeated in the summary,
statistics, summary offsets, CRCs on chunks, on the summary and on the whole data section (the one
check that covers metadata and indexes, which have no CRC of their own). One difference: a metadata or
attachment record closes the open chunk first, so the file holds records in the order they were
added (mcap's Writer puts them before the chunk still open).
"""

from __future__ import annotations

import struct
import sys
import zlib
from array import array
from typing import IO, NamedTuple

import numpy as np

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Attachment, AttachmentIndex, Channel, Chunk, ChunkIndex, DataEnd, Footer, Header,
                          Metadata, MetadataIndex, Schema, Statistics, SummaryOffset)

MAGIC = b"\x89MCAP0\r\n"
# opcode, record length, channel id, sequence, log time ns, publish time ns (then the payload)
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
_MESSAGE_FIXED = _MESSAGE_HEAD.size - 9  # the record length counts what follows opcode and length
_FOOTER_HEAD = struct.Struct("<BQQQ")
_INDEX_HEAD = struct.Struct("<BQHI")  # MessageIndex: opcode, length, channel id, records' byte length
_LITTLE_ENDIAN = sys.byteorder == "little"


def _compressor(compression: str):
    if compression == "zstd":
        import zstandard
        return zstandard.ZstdCompressor().compress
    if compression == "lz4":
        import lz4.frame
        return lz4.frame.compress
    if compression == "":
        return None
    raise ValueError(f"compression must be 'zstd', 'lz4' or '' (none), got {compression!r}")


class SealedChunk(NamedTuple):
    """A chunk taken off the writer (seal_chunk), not yet compressed or written."""

    data: bytearray  # its uncompressed records
    indexed: list  # [(channel id, array('Q') of log ns, offset pairs)], by each channel's first message


class ChunkWriter:
    """Writes one MCAP file to a binary stream (left open: the caller owns it).

    :param chunk_size: close a chunk once its uncompressed records pass this many bytes.
    :param compression: ``"zstd"``, ``"lz4"`` or ``""`` (none), per chunk.
    """

    def __init__(self, stream: IO[bytes], *, chunk_size: int = 1024 * 1024, compression: str = "zstd") -> None:
        self._stream = stream
        self._chunk_size = int(chunk_size)
        self._compression = compression
        self._compress = _compressor(compression)
        self._records = RecordBuilder()  # non-message records, written through to the stream
        self._chunk = bytearray()  # the open chunk's uncompressed records
        self._index: dict[int, array] = {}  # channel id -> (log ns, offset in chunk) pairs, flat
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._channel_counts: dict[int, int] = {}
        self._chunk_indexes = RecordBuilder()  # serialised as each chunk closes: ~200 B a chunk, not a ~1 kB object
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._message_count = 0
        self._start_ns = 0
        self._end_ns = 0
        self._chunk_count = 0
        self._position = 0  # bytes written to the stream (no tell(): the stream may be a pipe)
        self._data_crc = 0  # CRC-32 of the data section so far (written in the data end)
        self._in_data_section = True

    # -- setup ------------------------------------------------------------------------------
    def start(self, profile: str = "", library: str = "heave-hil") -> None:
        self._write(MAGIC)
        Header(profile=profile, library=library).write(self._records)
        self._write_records()

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas[schema.id] = schema
        self._append_definition(schema)
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str] | None = None) -> int:
        channel = Channel(id=len(self._channels) + 1, topic=topic, message_encoding=message_encoding,
                          schema_id=schema_id, metadata=dict(metadata or {}))
        self._channels[channel.id] = channel
        self._index[channel.id] = array("Q")
        self._append_definition(channel)
        return channel.id

    # -- the hot path ---------------------------------------------------------------------
    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0) -> None:
        """Append one Message record to the open chunk; closes the chunk once it is full.
        Raises (struct.error, KeyError) on an unknown channel or a field out of range, before
        anything is appended."""
        chunk = self._chunk
        head = _MESSAGE_HEAD.pack(Opcode.MESSAGE, _MESSAGE_FIXED + len(data), channel_id, sequence, log_time,
                                  publish_time)
        index = self._index[channel_id]
        index.append(log_time)
        index.append(len(chunk))
        chunk += head
        chunk += data
        if len(chunk) > self._chunk_size:
            self._close_chunk()

    # -- other records ------------------------------------------------------------------------
    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._close_chunk()
        record = Metadata(name=name, metadata=dict(data))
        offset = self._position
        record.write(self._records)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=self._records.count, name=name))
        self._write_records()

    def add_attachment(self, create_time: int, log_time: int, name: str, media_type: str, data: bytes) -> None:
        self._close_chunk()
        record = Attachment(create_time=create_time, log_time=log_time, name=name, media_type=media_type, data=data)
        offset = self._position
        record.write(self._records)
        self._attachment_indexes.append(AttachmentIndex(
            offset=offset, length=self._records.count, create_time=create_time, log_time=log_time,
            data_size=len(data), name=name, media_type=media_type))
        self._write_records()

    def flush(self) -> None:
        """Close the open chunk (if it holds a message) and flush the stream to the OS."""
        self._close_chunk()
        self._stream.flush()

    def finish(self) -> None:
        """Close the last chunk; write the data end, the summary and the footer."""
        self._close_chunk()
        data_crc = self._data_crc
        self._in_data_section = False
        DataEnd(data_section_crc=data_crc).write(self._records)
        self._write_records()
        summary_start = self._position
        summary = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, records=(), serialised: bytes = b"") -> None:
            start = summary.count
            summary.write(serialised)
            for record in records:
                record.write(summary)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                         group_length=summary.count - start))

        group(Opcode.SCHEMA, self._schemas.values())
        group(Opcode.CHANNEL, self._channels.values())
        group(Opcode.STATISTICS, [Statistics(
            message_count=self._message_count, schema_count=len(self._schemas), channel_count=len(self._channels),
            attachment_count=len(self._attachment_indexes), metadata_count=len(self._metadata_indexes),
            chunk_count=self._chunk_count, message_start_time=self._start_ns, message_end_time=self._end_ns,
            channel_message_counts=dict(self._channel_counts))])
        group(Opcode.CHUNK_INDEX, serialised=self._chunk_indexes.end())
        group(Opcode.ATTACHMENT_INDEX, self._attachment_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        offset_start = summary_start + summary.count
        for offset in offsets:
            offset.write(summary)
        body = summary.end()
        crc = zlib.crc32(_FOOTER_HEAD.pack(Opcode.FOOTER, 20, summary_start, offset_start), zlib.crc32(body))
        self._write(body)
        Footer(summary_start=summary_start, summary_offset_start=offset_start, summary_crc=crc).write(self._records)
        self._write_records()
        self._write(MAGIC)
        self._stream.flush()

    # -- internals ----------------------------------------------------------------------------
    def seal_chunk(self) -> SealedChunk | None:
        """Take the open chunk and its message indexes off the writer, without copying, compressing or
        writing them (None if it holds no message): messages added next go to a new chunk, and the
        caller writes this one with write_chunk, in seal order, e.g. while others keep adding messages."""
        # In order of each channel's first message in the chunk, as mcap's Writer has them
        indexed = sorted(((cid, pairs) for cid, pairs in self._index.items() if pairs), key=lambda item: item[1][1])
        if not indexed:
            return None  # schemas and channels alone stay in the chunk until a message joins them
        sealed = SealedChunk(self._chunk, indexed)
        self._chunk = bytearray()
        for cid, _ in indexed:
            self._index[cid] = array("Q")
        return sealed

    def _close_chunk(self) -> None:
        """Write the open chunk and its message indexes, if it holds a message."""
        sealed = self.seal_chunk()
        if sealed is not None:
            self.write_chunk(sealed)

    def write_chunk(self, sealed: SealedChunk) -> None:
        """Compress and write a sealed chunk and its message indexes; touches nothing add_message does."""
        data, indexed = bytes(sealed.data), sealed.indexed
        log_times = [np.frombuffer(pairs, dtype=np.uint64)[0::2] for _, pairs in indexed]  # no Python int per message
        start_ns = int(min(times.min() for times in log_times))
        end_ns = int(max(times.max() for times in log_times))
        compressed = self._compress(data) if self._compress is not None else data
        chunk_start = self._position
        Chunk(compression=self._compression, data=compressed, message_start_time=start_ns,
              message_end_time=end_ns, uncompressed_crc=zlib.crc32(data), uncompressed_size=len(data)
              ).write(self._records)
        chunk_length = self._records.count
        self._write_records()
        index_start = self._position
        index_offsets: dict[int, int] = {}
        parts = []
        for cid, pairs in indexed:
            index_offsets[cid] = index_start + sum(len(p) for p in parts)
            if not _LITTLE_ENDIAN:
                pairs.byteswap()
            body = pairs.tobytes()
            parts.append(_INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 6 + len(body), cid, len(body)) + body)
            count = len(pairs) // 2
            self._channel_counts[cid] = self._channel_counts.get(cid, 0) + count  # first-message order
            self._message_count += count
        self._write(b"".join(parts))
        ChunkIndex(
            message_start_time=start_ns, message_end_time=end_ns, chunk_start_offset=chunk_start,
            chunk_length=chunk_length, message_index_offsets=index_offsets,
            message_index_length=self._position - index_start, compression=self._compression,
            compressed_size=len(compressed), uncompressed_size=len(data)).write(self._chunk_indexes)
        if self._chunk_count == 0:
            self._start_ns, self._end_ns = start_ns, end_ns
        else:
            self._start_ns, self._end_ns = min(self._start_ns, start_ns), max(self._end_ns, end_ns)
        self._chunk_count += 1

    def _append_definition(self, record: Schema | Channel) -> None:
        """Into the open chunk, so a torn file holds every definition before its messages."""
        builder = RecordBuilder()
        record.write(builder)
        self._chunk += builder.end()
        if len(self._chunk) > self._chunk_size:
            self._close_chunk()

    def _write_records(self) -> None:
        self._write(self._records.end())

    def _write(self, data: bytes) -> None:
        """All of `data` to the stream (an unbuffered one may take it in parts); position and CRC move
        only once it is all out, so after an OSError they still say where the file's last whole record ends."""
        view = memoryview(data)
        while view:
            n = self._stream.write(view)
            if n is None:  # a non-blocking raw stream that took nothing: not ours to wait on
                raise BlockingIOError("the stream took no bytes")
            view = view[n:]
        if self._in_data_section:
            self._data_crc = zlib.crc32(data, self._data_crc)
        self._position += len(data)

    @property
    def position(self) -> int:
        """Bytes written so far: the end of the last whole record."""
        return self._position
