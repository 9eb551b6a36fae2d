"""What of an MCAP file can be trusted: every chunk's CRC, the summary's, the data-end CRC, the record
framing, decompression and each record's lengths and opcodes (pure: bytes in, a verdict out).

`verify(data)` walks the data section once. A chunk whose framing, decompression, CRC or inner records
do not check out is damaged: its messages are never passed on, and the walk resumes at the next record
when the damaged chunk's own length still leads to one, else at the next chunk that verifies (found by
scanning). Where the file has a summary whose CRC verifies, its chunk index says which chunks the file
must hold: an intact chunk the index does not list (a duplicate, a chunk spliced in from another file)
is dropped as not this file's, and a listed chunk not found intact is lost, with its time range and,
from the summary's statistics and the message indexes, how many messages of which channel it held.
Without a summary (a file torn by kill -9) the duplicates of an earlier chunk are dropped and what a
damaged chunk held is taken from the message indexes written after it, where they still parse.

Records outside chunks (metadata, attachments, schemas, channels) carry no CRC of their own in files
with a zero data-end CRC (ours), apart from attachments: they are kept when they parse and, where the
summary indexes them, agree with the index; an attachment also checks its own CRC.
"""
from __future__ import annotations

import bisect
import struct
import zlib
from dataclasses import dataclass, field

import lz4.frame
import zstandard

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX = 0x07, 0x08, 0x09, 0x0A
OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0B, 0x0C, 0x0D, 0x0E, 0x0F
KNOWN_OPCODES = frozenset(range(0x01, 0x10))
CHUNK_INNER_OPCODES = frozenset({OP_SCHEMA, OP_CHANNEL, OP_MESSAGE})
DATA_SECTION_OPCODES = frozenset({OP_HEADER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX,
                                  OP_ATTACHMENT, OP_METADATA, OP_DATA_END, OP_FOOTER})
COMPRESSIONS = ("", "zstd", "lz4")
MAX_UNCOMPRESSED = 1 << 31  # a chunk header claiming more is damaged (ours are ~1 MB)

_PREFIX = struct.Struct("<BQ")
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_CHUNK_HEAD = struct.Struct("<QQQI")  # message start ns, message end ns, uncompressed size, uncompressed crc
_MESSAGE_FIXED = 22  # channel id u16, sequence u32, log time u64, publish time u64
_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary start, summary offset start, summary crc
FOOTER_SIZE = _FOOTER.size  # the whole footer record, before the closing magic


@dataclass(frozen=True)
class ChunkSpan:
    """A chunk record that verified: where it is and what its header says."""

    offset: int  # of the record's opcode
    length: int  # of the whole record (opcode and length prefix included)
    start_ns: int  # message log times it holds
    end_ns: int
    compression: str
    compressed_size: int
    uncompressed_size: int
    uncompressed_crc: int
    channel_counts: dict[int, int] = field(default_factory=dict, compare=False)  # messages per channel id
    definitions: tuple[tuple[int, bytes], ...] = field(default=(), compare=False)  # (opcode, body) of its schemas, channels

    def key(self) -> tuple:
        """What a chunk index entry says of it (no CRC there): matches a relocated or duplicated chunk."""
        return (self.start_ns, self.end_ns, self.compression, self.compressed_size, self.uncompressed_size)


@dataclass(frozen=True)
class Lost:
    """Messages of one channel that a damaged or missing chunk held."""

    channel_id: int
    count: int | None  # None: not known (no index of it survived)
    first_ns: int | None  # their log times, where known
    last_ns: int | None


@dataclass(frozen=True)
class Damage:
    """A range of the file that was not passed on, and why."""

    offset: int
    length: int
    reason: str  # "chunk CRC mismatch", "not in the file's chunk index (duplicate or spliced)", ...
    start_ns: int | None = None  # log times of the messages the range held, where known
    end_ns: int | None = None
    lost: tuple[Lost, ...] = ()  # per channel, where known
    intact: bool = False  # the bytes verified, but are not this file's (dropped, not damaged)


@dataclass(frozen=True)
class TopLevel:
    """A record outside chunks that framed and parsed (its bytes are kept, never re-checksummed)."""

    offset: int
    opcode: int
    body: bytes


@dataclass
class Integrity:
    """The verdict of one file's walk."""

    size: int
    chunks: list[ChunkSpan] = field(default_factory=list)  # verified and this file's, in file order
    damage: list[Damage] = field(default_factory=list)  # damaged, torn, or dropped, in file order
    records: list[TopLevel] = field(default_factory=list)  # other records of the data section
    summary: str = "absent"  # "verified", "absent", "damaged: why"
    data_crc: str = "absent"  # "verified", "absent" (zero in the file), "mismatch", "not reached"
    summary_channel_counts: dict[int, int] | None = None  # from verified statistics
    summary_at: int | None = None  # offset of the summary that verified
    torn: bool = False  # the file ends inside a record (no footer)

    @property
    def summary_verified(self) -> bool:
        return self.summary.startswith("verified")

    @property
    def ok(self) -> bool:
        return not self.damage and self.data_crc != "mismatch" and not self.summary.startswith("damaged")

    def dropped_bytes(self) -> int:
        """Bytes in damaged or dropped ranges (each byte once)."""
        total, reach = 0, 0
        for d in sorted(self.damage, key=lambda d: d.offset):
            start, end = max(d.offset, reach), d.offset + d.length
            if end > start:
                total += end - start
            reach = max(reach, end)
        return total

    def problems(self) -> list[str]:
        """One line per damaged range (and per bad CRC outside chunks), for the operator."""
        lines = [f"bytes {d.offset}..{d.offset + d.length} ({d.length} B): {d.reason}" for d in self.damage]
        if self.summary.startswith("damaged"):
            lines.append(f"summary {self.summary}")
        if self.data_crc == "mismatch":
            lines.append(self.data_crc_line())
        return lines

    def data_crc_line(self) -> str:
        """What a data-end CRC mismatch tells: changed bytes, and where when nothing else explains it."""
        if any(not d.intact for d in self.damage):
            return "the data-end CRC does not match (the damage above changes it; other bytes may be changed too)"
        return ("the data-end CRC does not match: bytes outside the chunks were changed (metadata or indexes, "
                "which have no CRC of their own)")


class _Bad(Exception):
    """A record that does not check out; the message says why."""


def verify(data: bytes | memoryview) -> Integrity:
    """The integrity of a whole MCAP file's bytes."""
    buf = memoryview(data)
    result = Integrity(size=len(buf))
    if bytes(buf[: len(MAGIC)]) != MAGIC:
        result.damage.append(Damage(0, len(buf), "no MCAP magic at the start of the file"))
        return result
    footer = _footer(buf)
    index = _summary(buf, footer, result) if footer is not None else None
    if footer is not None and index is None and result.summary.startswith("damaged"):
        index = _shifted_summary(buf, footer, result)
    data_end = index.start if index is not None else len(buf)
    _walk(data, buf, len(MAGIC), data_end, result, stop_at_footer=index is None)
    if index is not None:
        _reconcile(buf, index, result)
    else:
        _drop_duplicates(result)
        _drop_out_of_order(result)
        result.torn = footer is None and not _ends_with_footer(buf)
        if result.torn and not any(d.reason.startswith("torn") for d in result.damage):
            result.damage.append(Damage(len(buf), 0, "torn: the file ends without its footer, after a whole record",
                                        *_times_around(result, len(buf))))
    result.damage.sort(key=lambda d: d.offset)
    for i, d in enumerate(result.damage):  # a range the walk could not frame: up to the next intact chunk
        if d.end_ns is None and not d.lost:
            after = [c.start_ns for c in result.chunks if c.offset > d.offset]
            result.damage[i] = Damage(d.offset, d.length, d.reason, d.start_ns, min(after) if after else None,
                                      d.lost, d.intact)
    return result


# -- the walk ---------------------------------------------------------------------------------------
def _walk(raw, buf: memoryview, pos: int, end: int, result: Integrity, stop_at_footer: bool) -> None:
    """Records from `pos` to `end`; on anything that does not check out, on to the next intact chunk."""
    lost_at: int | None = None  # the damage entry of a damaged chunk whose message indexes may follow
    while pos + _PREFIX.size <= end:
        opcode, length = _PREFIX.unpack_from(buf, pos)
        record_end = pos + _PREFIX.size + length
        chunk_times: tuple[int | None, int | None] = (None, None)
        if opcode not in DATA_SECTION_OPCODES:
            bad = f"opcode 0x{opcode:02x}, which no data-section record has"
        elif record_end > end:
            bad = (f"a record of {length} B runs past the end of the file" if end == len(buf)
                   else f"a record of {length} B runs past the data section")
        else:
            body = buf[pos + _PREFIX.size: record_end]
            bad = ""
            if opcode == OP_CHUNK:
                try:
                    result.chunks.append(check_chunk(body, pos, record_end - pos))
                    lost_at = None
                except _Bad as exc:
                    bad, chunk_times = f"chunk {exc}", _chunk_times(body)
            elif opcode == OP_MESSAGE_INDEX:
                times = _index_times(body)
                if times is None:
                    bad = "a message index that does not parse"
                elif lost_at is not None:  # what the damaged chunk before it held of one channel
                    _note_index(result, lost_at, _U16.unpack_from(body, 0)[0], times)
            elif opcode == OP_DATA_END:
                if len(body) != 4:
                    bad = f"a data end of {len(body)} B"
                else:
                    crc = _U32.unpack_from(body, 0)[0]
                    result.data_crc = "absent" if crc == 0 else (
                        "verified" if zlib.crc32(buf[:pos]) == crc else "mismatch")
                    return
            elif opcode == OP_FOOTER:
                if stop_at_footer:
                    return
                bad = "a footer inside the data section"
            else:
                try:
                    _check_top_level(opcode, body)
                    result.records.append(TopLevel(pos, opcode, bytes(body)))
                    lost_at = None
                except _Bad as exc:
                    bad = f"record 0x{opcode:02x} {exc}"
        if not bad:
            pos = record_end
            continue
        nxt = _next_chunk(raw, pos + 1, end)
        stop = end if nxt is None else nxt
        if opcode == OP_CHUNK and record_end <= stop and _frames_to(buf, record_end, stop):
            # Its own length still frames what follows up to the next intact chunk: keep those records.
            result.damage.append(Damage(pos, record_end - pos, bad, *chunk_times))
            lost_at = len(result.damage) - 1
            pos = record_end
            continue
        torn = nxt is None and end == len(buf) and not _ends_with_footer(buf)
        reason = f"torn: {bad}" if torn and record_end > end else bad
        result.damage.append(Damage(pos, stop - pos, reason, *(chunk_times if chunk_times[0] is not None
                                                                else _times_around(result, pos))))
        lost_at = None
        if nxt is None:
            return
        pos = nxt
    if pos < end and end == len(buf):
        result.damage.append(Damage(pos, end - pos, "torn: the last record is cut short", *_times_around(result, pos)))


def _frames_to(buf: memoryview, pos: int, stop: int) -> bool:
    """Records from `pos` frame exactly up to `stop`, or up to a data end before it."""
    while pos + _PREFIX.size <= stop:
        opcode, length = _PREFIX.unpack_from(buf, pos)
        if opcode not in DATA_SECTION_OPCODES or pos + _PREFIX.size + length > stop:
            return False
        if opcode == OP_DATA_END:
            return length == 4
        pos += _PREFIX.size + length
    return pos == stop


def check_chunk(body: memoryview | bytes, offset: int = 0, length: int = 0) -> ChunkSpan:
    """A chunk record's body checked through: header, compression, size, CRC, inner records."""
    span, records = _chunk_parts(body, offset, length)
    counts, definitions = _check_inner(decompress_chunk(span, records))
    return ChunkSpan(*[getattr(span, f) for f in _SPAN_FIELDS], channel_counts=counts, definitions=definitions)


def decompress_chunk(span: ChunkSpan, records: memoryview | bytes) -> bytes:
    """The uncompressed records of a chunk, checked against its size and CRC; _Bad otherwise."""
    try:
        if span.compression == "zstd":
            data = zstandard.ZstdDecompressor().decompress(bytes(records), max_output_size=span.uncompressed_size)
        elif span.compression == "lz4":
            data = lz4.frame.decompress(bytes(records))
        else:
            data = bytes(records)
    except (zstandard.ZstdError, RuntimeError, ValueError) as exc:  # lz4's corrupt frame is a RuntimeError
        raise _Bad(f"does not decompress ({span.compression}): {exc}") from None
    if len(data) != span.uncompressed_size:
        raise _Bad(f"decompresses to {len(data)} B, its header says {span.uncompressed_size} B")
    if span.uncompressed_crc and zlib.crc32(data) != span.uncompressed_crc:
        raise _Bad("CRC mismatch")
    return data


def chunk_records(buf: memoryview | bytes, offset: int, length: int) -> bytes:
    """The verified uncompressed records of the chunk record at `offset` (reading: the walk found it intact)."""
    body = memoryview(buf)[offset + _PREFIX.size: offset + length]
    span, records = _chunk_parts(body, offset, length)
    return decompress_chunk(span, records)


_SPAN_FIELDS = ("offset", "length", "start_ns", "end_ns", "compression", "compressed_size", "uncompressed_size",
                "uncompressed_crc")


def _chunk_parts(body: memoryview | bytes, offset: int, length: int) -> tuple[ChunkSpan, memoryview]:
    body = memoryview(body)
    if len(body) < _CHUNK_HEAD.size + 4:
        raise _Bad(f"header cut short ({len(body)} B)")
    start_ns, end_ns, size, crc = _CHUNK_HEAD.unpack_from(body, 0)
    p = _CHUNK_HEAD.size
    name_len = _U32.unpack_from(body, p)[0]
    p += 4
    if p + name_len + 8 > len(body):
        raise _Bad(f"compression name of {name_len} B runs past the record")
    try:
        compression = bytes(body[p: p + name_len]).decode()
    except UnicodeDecodeError:
        raise _Bad("compression name is not text") from None
    if compression not in COMPRESSIONS:
        raise _Bad(f"unknown compression {compression[:20]!r}")
    p += name_len
    records_len = _U64.unpack_from(body, p)[0]
    p += 8
    if p + records_len != len(body):
        raise _Bad(f"records of {records_len} B do not fill the record ({len(body) - p} B)")
    if size > MAX_UNCOMPRESSED or start_ns > end_ns:
        raise _Bad(f"header implausible (size {size} B, times {start_ns}..{end_ns})")
    span = ChunkSpan(offset, length, start_ns, end_ns, compression, records_len, size, crc)
    return span, body[p:]


def _check_inner(data: bytes) -> tuple[dict[int, int], tuple[tuple[int, bytes], ...]]:
    """Every record inside a chunk frames exactly and is a schema, channel or message; returns the
    messages per channel id and the schema and channel records' bodies."""
    p, n = 0, len(data)
    counts: dict[int, int] = {}
    definitions = []
    while p < n:
        if p + _PREFIX.size > n:
            raise _Bad(f"inner record prefix cut short at {p}")
        opcode, length = _PREFIX.unpack_from(data, p)
        if opcode not in CHUNK_INNER_OPCODES:
            raise _Bad(f"inner record opcode 0x{opcode:02x} at {p}")
        if opcode == OP_MESSAGE and length < _MESSAGE_FIXED:
            raise _Bad(f"message record of {length} B at {p}")
        body_at = p + _PREFIX.size
        p = body_at + length
        if p > n:
            raise _Bad(f"inner record runs past the chunk at {p}")
        if opcode == OP_MESSAGE:
            channel_id = _U16.unpack_from(data, body_at)[0]
            counts[channel_id] = counts.get(channel_id, 0) + 1
        else:
            body = data[body_at:p]
            try:
                _check_top_level(opcode, memoryview(body))
            except _Bad as exc:
                raise _Bad(f"inner record 0x{opcode:02x}: {exc}") from None
            definitions.append((opcode, body))
    return counts, tuple(definitions)


def _chunk_times(body: memoryview) -> tuple[int | None, int | None]:
    """A damaged chunk's header times, where they look like times (they are not verified)."""
    if len(body) < 16:
        return None, None
    start_ns, end_ns = struct.unpack_from("<QQ", body, 0)
    return (start_ns, end_ns) if start_ns <= end_ns else (None, None)


def _times_around(result: Integrity, pos: int) -> tuple[int | None, int | None]:
    """The log times between the last intact chunk before `pos` and the first after (filled in later)."""
    before = [c.end_ns for c in result.chunks if c.offset < pos]
    return (max(before) if before else None), None


def _next_chunk(raw, pos: int, end: int) -> int | None:
    """The offset of the next chunk record from `pos` that verifies, scanning byte by byte (raw: bytes or
    an mmap, anything with find)."""
    while True:
        pos = raw.find(b"\x06", pos, end)
        if pos < 0 or pos + _PREFIX.size > end:
            return None
        length = _U64.unpack_from(raw, pos + 1)[0]
        record_end = pos + _PREFIX.size + length
        if record_end <= end:
            try:
                check_chunk(memoryview(raw)[pos + _PREFIX.size: record_end], pos, record_end - pos)
                return pos
            except _Bad:
                pass
        pos += 1


def _check_top_level(opcode: int, body: memoryview) -> None:
    """A record outside chunks (or a definition inside one) parses by the spec's layout and fills its
    record exactly (a changed length cannot pass), and an attachment's CRC holds."""
    try:
        n = len(body)
        if opcode == OP_HEADER:
            end = _str(body, _str(body, 0))
        elif opcode == OP_SCHEMA:
            p = _str(body, _str(body, 2))
            end = p + 4 + _U32.unpack_from(body, p)[0]
        elif opcode == OP_CHANNEL:
            end = _check_map(body, _str(body, _str(body, 4)))
        elif opcode == OP_MESSAGE:
            end = n if n >= _MESSAGE_FIXED else -1
        elif opcode == OP_METADATA:
            end = _check_map(body, _str(body, 0))
        elif opcode == OP_ATTACHMENT:
            p = _str(body, _str(body, 16))  # after log time, create time: name, media type
            p += 8 + _U64.unpack_from(body, p)[0]
            crc = _U32.unpack_from(body, p)[0] if p + 4 <= n else 0
            if crc and zlib.crc32(body[:p]) != crc:
                raise _Bad("attachment CRC mismatch")
            end = p + 4
        else:
            raise _Bad("is not a record of the data section")
        if end != n:
            raise _Bad(f"fields do not fill the record ({end} of {n} B)")
    except (struct.error, UnicodeDecodeError) as exc:
        raise _Bad(f"does not parse: {exc}") from None


def _str(body: memoryview, p: int) -> int:
    """Past a length-prefixed UTF-8 string at `p`; _Bad when it runs past the record or is not text."""
    size = _U32.unpack_from(body, p)[0]
    if p + 4 + size > len(body):
        raise _Bad(f"a string of {size} B runs past the record")
    bytes(body[p + 4: p + 4 + size]).decode()
    return p + 4 + size


def _check_map(body: memoryview, p: int) -> int:
    """A map<string, string>: its byte length, then key/value strings; returns the end offset."""
    size = _U32.unpack_from(body, p)[0]
    p += 4
    end = p + size
    if end > len(body):
        raise _Bad(f"map of {size} B runs past the record")
    while p < end:
        p = _str(body, _str(body, p))
    if p != end:
        raise _Bad("map entries do not fill the map")
    return end


# -- the summary --------------------------------------------------------------------------------------
@dataclass
class _Index:
    start: int  # where the summary is (bytes inserted or removed before it move it from where the footer says)
    chunks: list[tuple[int, int, tuple, dict[int, int], int]]  # (offset, length, key, message index offsets, index length)
    metadata: dict[int, tuple[int, str]]  # offset -> (length, name)
    attachments: dict[int, int]  # offset -> length
    channel_counts: dict[int, int] | None


def _ends_with_footer(buf: memoryview) -> bool:
    return len(buf) >= _FOOTER.size + len(MAGIC) and bytes(buf[-len(MAGIC):]) == MAGIC


def _footer(buf: memoryview) -> tuple[int, int, int] | None:
    """(summary start, summary offset start, summary crc) of a file that ends with a footer and magic."""
    if not _ends_with_footer(buf) or len(buf) < len(MAGIC) * 2 + _FOOTER.size:
        return None
    opcode, length, start, offset_start, crc = _FOOTER.unpack_from(buf, len(buf) - len(MAGIC) - _FOOTER.size)
    if opcode != OP_FOOTER or length != 20:
        return None
    return start, offset_start, crc


DATA_END_HEAD = bytes([OP_DATA_END]) + _U64.pack(4)


def _shifted_summary(buf: memoryview, footer: tuple[int, int, int], result: Integrity) -> _Index | None:
    """The summary after the last data end whose following bytes verify against the footer's CRC: bytes
    inserted into or cut from the data section move it without changing it (or the footer)."""
    raw = bytes(buf)
    end = len(buf) - len(MAGIC) - _FOOTER.size
    for _ in range(64):
        at = raw.rfind(DATA_END_HEAD, len(MAGIC), end)
        if at < 0:
            return None
        probe = Integrity(size=len(buf))
        index = _summary(buf, footer, probe, start=at + len(DATA_END_HEAD) + 4)
        if index is not None:
            result.summary = f"verified, found {index.start - footer[0]:+d} B from where the footer says"
            result.summary_channel_counts, result.summary_at = probe.summary_channel_counts, probe.summary_at
            return index
        end = at
    return None


def _summary(buf: memoryview, footer: tuple[int, int, int], result: Integrity, start: int | None = None) -> _Index | None:
    """The summary's indexes where its CRC verifies (else None: the walk is all there is)."""
    claimed, _offset_start, crc = footer
    start = claimed if start is None else start
    footer_at = len(buf) - len(MAGIC) - _FOOTER.size
    if start == 0:
        result.summary = "absent"
        return None
    if not len(MAGIC) <= start <= footer_at:
        result.summary = f"damaged: summary start {start} outside the file"
        return None
    if crc and zlib.crc32(buf[start: footer_at + _FOOTER.size - 4]) != crc:
        result.summary = "damaged: summary CRC mismatch (the chunk index is not used)"
        return None
    index = _Index(start, [], {}, {}, None)
    pos = start
    try:
        while pos < footer_at:
            opcode, length = _PREFIX.unpack_from(buf, pos)
            body = buf[pos + _PREFIX.size: pos + _PREFIX.size + length]
            if opcode == OP_CHUNK_INDEX:
                index.chunks.append(_chunk_index(body))
            elif opcode == OP_METADATA_INDEX:
                offset, rec_len = struct.unpack_from("<QQ", body, 0)
                n = _U32.unpack_from(body, 16)[0]
                index.metadata[offset] = (rec_len, bytes(body[20: 20 + n]).decode())
            elif opcode == OP_ATTACHMENT_INDEX:
                offset, rec_len = struct.unpack_from("<QQ", body, 0)
                index.attachments[offset] = rec_len
            elif opcode == OP_STATISTICS:
                index.channel_counts = _statistics_counts(body)
            pos += _PREFIX.size + length
    except (struct.error, UnicodeDecodeError) as exc:
        result.summary = f"damaged: the summary does not parse ({exc})"
        return None
    result.summary = "verified" if crc else "absent"
    result.summary_channel_counts = index.channel_counts
    result.summary_at = start if crc else None
    return index if crc else None  # no CRC: nothing proves the index, so it decides nothing


def _chunk_index(body: memoryview) -> tuple[int, int, tuple, dict[int, int], int]:
    start_ns, end_ns, offset, length, map_len = struct.unpack_from("<QQQQI", body, 0)
    p = 36
    offsets = {}
    for q in range(p, p + map_len, 10):
        channel_id, at = struct.unpack_from("<HQ", body, q)
        offsets[channel_id] = at
    p += map_len
    index_len = _U64.unpack_from(body, p)[0]
    p += 8
    n = _U32.unpack_from(body, p)[0]
    compression = bytes(body[p + 4: p + 4 + n]).decode()
    p += 4 + n
    compressed, uncompressed = struct.unpack_from("<QQ", body, p)
    return offset, length, (start_ns, end_ns, compression, compressed, uncompressed), offsets, index_len


def _statistics_counts(body: memoryview) -> dict[int, int]:
    p = 8 + 2 + 4 + 4 + 4 + 4 + 8 + 8  # message count, schema, channel, attachment, metadata, chunk counts, times
    size = _U32.unpack_from(body, p)[0]
    p += 4
    counts = {}
    for q in range(p, p + size, 10):
        channel_id, count = struct.unpack_from("<HQ", body, q)
        counts[channel_id] = count
    return counts


def _reconcile(buf: memoryview, index: _Index, result: Integrity) -> None:
    """Keep the intact chunks the index lists (each once), drop the others, state the listed ones lost."""
    listed: dict[tuple, list[tuple[int, int, tuple, dict[int, int], int]]] = {}
    for entry in index.chunks:
        listed.setdefault(entry[2], []).append(entry)
    kept: list[ChunkSpan] = []
    at_place = set()
    for span in result.chunks:  # where the index says first, so a copy elsewhere is the one dropped
        exact = [e for e in listed.get(span.key(), ()) if e[0] == span.offset]
        if exact:
            listed[span.key()].remove(exact[0])
            at_place.add(span.offset)
    for span in result.chunks:
        candidates = listed.get(span.key())
        if span.offset in at_place:
            kept.append(span)
        elif candidates:  # moved (bytes inserted or removed before it): still the chunk the index lists
            candidates.pop(0)
            kept.append(span)
        else:
            result.damage.append(_dropped(span, "an intact chunk not in the file's chunk index (a duplicate, or "
                                                "spliced in from another file)"))
    result.chunks = kept
    missing = [e for entries in listed.values() for e in entries]
    damaged_at = {d.offset: i for i, d in enumerate(result.damage) if not d.intact}
    for offset, length, key, index_offsets, _index_len in sorted(missing):
        lost = tuple(_lost_from_index(buf, channel_id, at, key[0], key[1])
                     for channel_id, at in sorted(index_offsets.items()))
        i = damaged_at.get(offset)
        if i is not None:
            d = result.damage[i]
            result.damage[i] = Damage(d.offset, d.length, d.reason, key[0], key[1], lost)
        else:  # inside a range the walk could not frame, or the bytes are gone
            result.damage.append(Damage(offset, length, "a chunk the index lists is not in the file intact",
                                        key[0], key[1], lost))
    # Ranges the walk found damaged and the index does not list as chunks (e.g. torn framing between them)
    # keep the times the walk saw; their messages are counted in the chunks above.
    metadata = {(length, name) for length, name in index.metadata.values()}
    attachments = set(index.attachments.values())
    for record in list(result.records):  # metadata and attachments must agree with the summary's index
        length = len(record.body) + _PREFIX.size
        if record.opcode == OP_METADATA and (length, _metadata_name(record.body)) in metadata:
            continue
        if record.opcode == OP_ATTACHMENT and length in attachments:
            continue
        if record.opcode in (OP_METADATA, OP_ATTACHMENT):
            result.records.remove(record)
            result.damage.append(Damage(record.offset, len(record.body) + _PREFIX.size,
                                        f"record 0x{record.opcode:02x} not in the summary's index: dropped"))


def _metadata_name(body: bytes) -> str:
    return bytes(body[4: _str(memoryview(body), 0)]).decode()


def _lost_from_index(buf: memoryview, channel_id: int, at: int, start_ns: int, end_ns: int) -> Lost:
    """A lost chunk's messages of one channel from its message index record, where that still checks out."""
    try:
        opcode, length = _PREFIX.unpack_from(buf, at)
        cid, size = struct.unpack_from("<HI", buf, at + _PREFIX.size)
        if opcode != OP_MESSAGE_INDEX or cid != channel_id or 6 + size != length or size % 16:
            raise ValueError
        times = [struct.unpack_from("<Q", buf, at + 15 + q)[0] for q in range(0, size, 16)]
        if times and not all(start_ns <= t <= end_ns for t in times):
            raise ValueError
        return Lost(channel_id, len(times), min(times) if times else None, max(times) if times else None)
    except (struct.error, ValueError):
        return Lost(channel_id, None, start_ns, end_ns)


def _index_times(body: memoryview) -> list[int] | None:
    """The log times of a message index record's entries (None: it does not parse)."""
    if len(body) < 6:
        return None
    _cid, size = struct.unpack_from("<HI", body, 0)
    if 6 + size != len(body) or size % 16:
        return None
    return [struct.unpack_from("<Q", body, 6 + q)[0] for q in range(0, size, 16)]


def _note_index(result: Integrity, i: int, channel_id: int, times: list[int]) -> None:
    d = result.damage[i]
    lost = Lost(channel_id, len(times), min(times) if times else None, max(times) if times else None)
    result.damage[i] = Damage(d.offset, d.length, d.reason, d.start_ns, d.end_ns, (*d.lost, lost), d.intact)


def _dropped(span: ChunkSpan, why: str) -> Damage:
    """An intact chunk that is not this file's: dropped, and said why (it loses nothing of the file)."""
    return Damage(span.offset, span.length, f"{why}: dropped", span.start_ns, span.end_ns, intact=True)


def _drop_duplicates(result: Integrity) -> None:
    """Without an index: a chunk equal in header and CRC to an earlier one is a duplicate."""
    seen: set[tuple] = set()
    kept = []
    for span in result.chunks:
        key = (*span.key(), span.uncompressed_crc)
        if key in seen:
            result.damage.append(_dropped(span, "a duplicate of an earlier chunk"))
            continue
        seen.add(key)
        kept.append(span)
    result.chunks = kept


OUT_OF_ORDER_NS = 1_000_000_000  # a chunk's first log time this far outside its neighbours' is not this file's


def _drop_out_of_order(result: Integrity) -> None:
    """Without an index: one recorder writes chunks in the order of their first log times (a later chunk
    can start microseconds earlier only when two threads race at a seal). A chunk whose first time is
    far out of that order (the longest ordered run through the file) came from another file."""
    chunks = result.chunks
    if len(chunks) < 2:
        return
    starts = [c.start_ns for c in chunks]
    on_run = _longest_ordered(starts)
    kept = []
    for i, span in enumerate(chunks):
        if i in on_run:
            kept.append(span)
            continue
        before = [starts[j] for j in range(i - 1, -1, -1) if j in on_run][:1]
        after = [starts[j] for j in range(i + 1, len(chunks)) if j in on_run][:1]
        low = before[0] - OUT_OF_ORDER_NS if before else -1
        high = after[0] + OUT_OF_ORDER_NS if after else float("inf")
        if low <= span.start_ns <= high:
            kept.append(span)
        else:
            result.damage.append(_dropped(span, "an intact chunk far out of the file's time order (spliced in "
                                                "from another file)"))
    result.chunks = kept


def _longest_ordered(values: list[int]) -> set[int]:
    """Indexes of a longest non-decreasing subsequence (patience sorting, O(n log n))."""
    tails: list[int] = []  # the smallest tail value of a run of each length
    tail_at: list[int] = []  # its index
    parent = [-1] * len(values)
    for i, v in enumerate(values):
        k = bisect.bisect_right(tails, v)
        if k == len(tails):
            tails.append(v)
            tail_at.append(i)
        else:
            tails[k], tail_at[k] = v, i
        parent[i] = tail_at[k - 1] if k else -1
    out, i = set(), tail_at[-1] if tail_at else -1
    while i >= 0:
        out.add(i)
        i = parent[i]
    return out
