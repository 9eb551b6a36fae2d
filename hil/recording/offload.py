"""A recorder in a child process: the caller only frames bytes; the MCAP work runs on another core.

`hil sim` produces ~1000 messages per simulated second; writing them (~5 us each in the mcap
writer) in the simulation's own process would cost a third of its time. Frames go over a pipe
in batches; the child owns a McapRecorder (same flush policy: chunks closed every 0.1 s, so a
kill -9 of either process leaves a file readable up to the last flush).
"""
from __future__ import annotations

import multiprocessing as mp
import struct
from pathlib import Path

from hil.messages import message_class_by_name, schema_name
from hil.recording.writer import McapRecorder, RecorderStats

_FRAME = struct.Struct("<HIQQI")  # channel index, payload length, log time, publish time, sequence
_BATCH_MESSAGES = 512


def _child(conn, parent_end, path: str, flush_interval_s: float) -> None:
    parent_end.close()  # our copy of the parent's end (fork): with it closed, the parent's death is an EOF here
    channel_ids: list[int] = []
    orphaned = False
    with McapRecorder(path, flush_interval_s=flush_interval_s, validate_payloads=False) as rec:
        while True:
            try:
                kind, body = conn.recv()
            except EOFError:  # the parent died (a kill, a test's timeout): close the file, never outlive it
                orphaned = True
                break
            if kind == "frames":
                frames = []
                offset, end = 0, len(body)
                unpack = _FRAME.unpack_from
                size = _FRAME.size
                while offset < end:
                    index, length, log_ns, pub_ns, seq = unpack(body, offset)
                    offset += size
                    frames.append((index, body[offset:offset + length], log_ns, pub_ns, seq))
                    offset += length
                rec.write_frames(frames, channel_ids)  # our own encoders made these: no re-validation
            elif kind == "channel":
                topic, type_name = body
                channel_ids.append(rec.add_channel(topic, message_class_by_name(type_name)))
            elif kind == "metadata":
                rec.add_metadata(*body)
            elif kind == "attachment":
                name, data, media_type = body
                rec.add_attachment(name, data, media_type=media_type)
            elif kind == "close":
                break
        stats = rec.close()
    if not orphaned:
        conn.send(stats)
    conn.close()


class RecorderProcess:
    """McapRecorder's write/add_channel/add_metadata/add_attachment/close, with the writing in a child process."""

    def __init__(self, path: Path | str, flush_interval_s: float = 0.1):
        ctx = mp.get_context("fork")  # the child needs nothing but what is already imported
        self._conn, child_conn = ctx.Pipe()
        self._proc = ctx.Process(target=_child, args=(child_conn, self._conn, str(path), flush_interval_s), daemon=True)
        self._proc.start()
        child_conn.close()
        self._index: dict[str, int] = {}
        self._parts: list[bytes] = []
        self._pending = 0
        self._pack = _FRAME.pack
        self.stats: RecorderStats | None = None

    def add_channel(self, topic: str, message_class) -> None:
        self._index[topic] = len(self._index)
        self._conn.send(("channel", (topic, schema_name(message_class))))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._conn.send(("metadata", (name, data)))

    def add_attachment(self, name: str, data: bytes, *, media_type: str = "application/octet-stream") -> None:
        self._conn.send(("attachment", (name, data, media_type)))

    def write(self, topic: str, payload: bytes, log_time_ns: int, publish_time_ns: int, sequence: int = 0) -> None:
        self._parts.append(self._pack(self._index[topic], len(payload), log_time_ns, publish_time_ns,
                                      sequence & 0xFFFFFFFF))
        self._parts.append(payload)
        self._pending += 1
        if self._pending >= _BATCH_MESSAGES:
            self.flush()

    def flush(self) -> None:
        if self._parts:
            self._conn.send(("frames", b"".join(self._parts)))
            self._parts.clear()
            self._pending = 0

    def close(self, timeout_s: float = 60.0) -> RecorderStats:
        self.flush()
        self._conn.send(("close", None))
        if not self._conn.poll(timeout_s):
            self._proc.kill()
            raise RuntimeError(f"the recorder process did not finish writing within {timeout_s} s")
        self.stats = self._conn.recv()
        self._proc.join(timeout_s)
        return self.stats
