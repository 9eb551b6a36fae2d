"""Rewrite a torn or damaged MCAP file as a complete one that holds every message that verifies.

Reads through hil.recording.reader (so through hil.recording.integrity): the messages of every
intact chunk, and of a torn tail as far as whole chunks verify, in file order with their log time,
publish time and sequence; the header's profile; every schema, channel, metadata and attachment
record that checked out. Nothing that failed a check is copied, so no bytes that could not be
verified get fresh CRCs. What was dropped, and why, is in the output's "hil.recover" metadata record
(and in RecoverResult.dropped). Payload bytes are copied verbatim; the input is never modified.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Header

from hil.recording.chunk_writer import ChunkWriter
from hil.recording.reader import open_recording

RECOVERED_SUFFIX = ".recovered.mcap"
METADATA_NAME = "hil.recover"


class NotAnMcapFile(ValueError):
    """The input does not start with the MCAP magic."""


@dataclasses.dataclass(frozen=True)
class RecoverResult:
    path_out: str
    messages: int
    schemas: int
    channels: int
    metadata: int
    attachments: int
    input_bytes: int       # size of the input file
    readable_bytes: int    # bytes that verified or were framed (the input less the dropped ranges)
    was_complete: bool     # the input had its footer
    read_error: str        # why reading stopped early or what did not verify, if anything
    dropped: tuple[str, ...] = ()  # one line per range or stream loss dropped, with why
    torn_bytes: int = 0    # of the dropped bytes, those of a torn tail

    @property
    def dropped_bytes(self) -> int:
        """Bytes of the input not carried over: a torn tail and every damaged range."""
        return self.input_bytes - self.readable_bytes


def default_output_path(path_in: str | os.PathLike[str]) -> str:
    base = os.fspath(path_in)
    if base.endswith(".mcap"):
        base = base[: -len(".mcap")]
    return base + RECOVERED_SUFFIX


def recover(path_in: str | os.PathLike[str], path_out: str | os.PathLike[str] | None = None) -> RecoverResult:
    """Copy every record of ``path_in`` that verifies into a complete MCAP at ``path_out`` (default
    ``<name>.recovered.mcap`` beside it). Returns what was kept and what was dropped."""
    path_out = default_output_path(path_in) if path_out is None else os.fspath(path_out)
    if os.path.abspath(path_out) == os.path.abspath(os.fspath(path_in)):
        raise ValueError(f"recover writes a new file; path_out equals path_in ({path_out})")
    rec = open_recording(path_in)
    integrity = rec.integrity
    if integrity.damage and integrity.damage[0].offset == 0 and integrity.damage[0].reason.startswith("no MCAP magic"):
        raise NotAnMcapFile(f"{os.fspath(path_in)} does not start with the MCAP magic")
    header = next((Header.read(ReadDataStream(io.BytesIO(r.body))) for r in integrity.records
                   if r.opcode == Opcode.HEADER), None)
    dropped = [f"bytes {d.offset}..{d.offset + d.length}: {d.reason}" for d in integrity.damage]
    dropped += rec.damage_lines()
    temporary = path_out + ".partial"
    counts = dict(messages=0, schemas=0, channels=0, metadata=0, attachments=0)
    with open(temporary, "wb") as out:
        writer = ChunkWriter(out)
        writer.start(profile=header.profile if header else "", library=(header.library if header else "")
                     or "heave-hil recover")
        schema_ids = {}
        for sid, schema in sorted(rec._schemas.items()):
            schema_ids[sid] = writer.register_schema(schema.name, schema.encoding, schema.data)
        counts["schemas"] = len(schema_ids)
        channel_ids = {}
        for cid in sorted(rec.channels):
            channel = rec._mcap_channels[cid]
            channel_ids[cid] = writer.register_channel(channel.topic, channel.message_encoding,
                                                       schema_ids.get(channel.schema_id, 0), dict(channel.metadata))
        counts["channels"] = len(channel_ids)
        for channel_id, sequence, log_time, publish_time, data in rec._iter_raw(set(channel_ids)):
            writer.add_message(channel_ids[channel_id], log_time, bytes(data), publish_time, sequence)
            counts["messages"] += 1
        for name, values in rec.metadata.items():
            if name != METADATA_NAME:
                writer.add_metadata(name, values)
                counts["metadata"] += 1
        for attachment in rec.attachments:
            writer.add_attachment(attachment.create_time_ns, attachment.log_time_ns, attachment.name,
                                  attachment.media_type, attachment.data)
            counts["attachments"] += 1
        if dropped:
            writer.add_metadata(METADATA_NAME, {"source": os.path.basename(os.fspath(path_in)),
                                                "dropped": json.dumps(dropped)})
        writer.finish()
        out.flush()
        os.fsync(out.fileno())
    os.replace(temporary, path_out)
    torn = sum(d.length for d in integrity.damage if d.reason.startswith("torn"))
    return RecoverResult(path_out=path_out, input_bytes=integrity.size,
                         readable_bytes=integrity.size - integrity.dropped_bytes(),
                         was_complete=not rec.truncated, read_error=rec.read_error, dropped=tuple(dropped),
                         torn_bytes=torn, **counts)
