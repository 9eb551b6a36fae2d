"""McapRecorder: writes protobuf payloads, as received, into one MCAP file (via ChunkWriter).

Loss bound on ``kill -9``: chunks are closed and the file object flushed to the OS at
least every ``flush_interval_s`` of (injectable) clock time, so a torn file still holds
every message written up to the last flush; :func:`hil.recording.recover.recover` turns
it back into an indexed MCAP. The flush is checked on every ``write`` and by
``maybe_flush()`` (call it from an idle loop), or, with ``background_flush=True``, by a thread
of its own only.

Telemetry policy: ``write`` never raises on a bad payload, an unknown topic or an I/O
error. It counts them in :attr:`McapRecorder.stats` and goes on (``strict=True`` raises
instead, for CI).
"""

from __future__ import annotations

import dataclasses
import errno
import logging
import os
import sys
import threading
import time
from typing import IO, Any, Callable, Mapping

from google.protobuf.message import DecodeError, Message

from hil.messages import file_descriptor_set, schema_name
from hil.recording.chunk_writer import ChunkWriter

_log = logging.getLogger(__name__)

_COMPRESSION = {"zstd": "zstd", "lz4": "lz4", "none": ""}  # option name -> the MCAP chunk's compression field
_UINT64_LIMIT = 1 << 64
_UINT32_MASK = 0xFFFFFFFF


def _is_uint64(value: object) -> bool:
    return type(value) is int and 0 <= value < _UINT64_LIMIT


FILE_CHECK_S = 1.0  # how often the recorder checks that its path is still its file


class RecorderClosed(RuntimeError):
    """The recorder was used after close()."""


@dataclasses.dataclass
class RecorderStats:
    """Counters a recorder reports (cumulative since it was opened)."""

    messages_written: int = 0
    payload_bytes_written: int = 0
    rejected_payloads: int = 0   # not bytes, or not parseable as the channel's type
    rejected_times: int = 0      # log/publish time not a uint64 ns
    unknown_topics: int = 0      # write() to a topic with no add_channel()
    write_errors: int = 0        # I/O or other errors while writing
    flushes: int = 0
    last_error: str = ""
    failure: str = ""            # the I/O error that ended the file early (it reads back up to it), if one


class McapRecorder:
    """A context manager over :class:`ChunkWriter` with a bounded-loss flush policy.

    :param output: file path or binary file object (left open when given as an object).
    :param flush_interval_s: close the chunk and flush to the OS at least this often, s.
    :param clock: returns seconds (monotonic); injected so tests need no sleeps.
    :param compression: ``"zstd"`` (default), ``"lz4"`` or ``"none"``, per chunk.
    :param chunk_size: also close a chunk once it holds this many bytes (not with background_flush:
        there only the flusher closes chunks, so no writer thread ever compresses one).
    :param validate_payloads: parse each payload with its channel's class and reject
        (count, do not write) those that fail; ~0.7 us per 150-byte message.
    :param fsync: also ``os.fsync`` at each flush (survives power loss, costs ms).
    :param background_flush: run a daemon thread that calls ``maybe_flush`` each
        ``flush_interval_s`` of real time, so an idle recorder still flushes. It compresses and
        writes each chunk outside the lock that ``write`` takes: writers never wait for zstd.
    :param strict: raise on a bad payload / unknown topic instead of counting it.

    Thread-safe: ``write`` may be called from several subscriber callbacks at once.
    """

    def __init__(
        self,
        output: str | os.PathLike[str] | IO[bytes],
        *,
        flush_interval_s: float = 0.1,
        clock: Callable[[], float] = time.monotonic,
        compression: str = "zstd",
        chunk_size: int = 1024 * 1024,
        validate_payloads: bool = True,
        fsync: bool = False,
        background_flush: bool = False,
        strict: bool = False,
        profile: str = "",
        library: str = "heave-hil",
    ) -> None:
        if compression not in _COMPRESSION:
            raise ValueError(f"compression must be one of {sorted(_COMPRESSION)}, got {compression!r}")
        if not flush_interval_s > 0:
            raise ValueError(f"flush_interval_s must be > 0, got {flush_interval_s!r}")
        self._path = os.fspath(output) if isinstance(output, (str, os.PathLike)) else None
        self._checked_at = clock()
        if isinstance(output, (str, os.PathLike)):
            # Unbuffered: every byte ChunkWriter counts as written is with the OS, so on a full or failing
            # disk the file can be cut back to its last whole record (see _fail); chunks go out whole anyway.
            self._stream: IO[bytes] = open(output, "wb", buffering=0)
            self._owns_stream = True
        else:
            self._stream = output
            self._owns_stream = False
        # With the flusher, chunks close on its interval only (see chunk_size): no writer ever writes the
        # stream, so maybe_flush may write a chunk outside _lock.
        self._flush_off_lock = background_flush
        self._writer = ChunkWriter(self._stream, chunk_size=sys.maxsize if background_flush else chunk_size,
                                   compression=_COMPRESSION[compression])
        self._writer.start(profile=profile, library=library)
        self._flush_interval_s = float(flush_interval_s)
        self._clock = clock
        self._validate = validate_payloads
        self._fsync = fsync
        self._strict = strict
        self._lock = threading.Lock()  # the open chunk and the counters
        self._io_lock = threading.Lock()  # the stream: taken after _lock, or alone by a flush in progress
        self._closed = False
        self._schema_ids: dict[str, int] = {}
        # topic -> (channel id, message class, scratch instance that validates payloads)
        self._channels: dict[str, tuple[int, type[Message], Message]] = {}
        self.stats = RecorderStats()
        self._good_end = 0  # bytes known to be whole records with the OS (after the last successful flush)
        self._flush_locked()
        self._last_flush = clock()
        self._stop_flusher = threading.Event()
        self._flusher: threading.Thread | None = None
        if background_flush:
            self._flusher = threading.Thread(target=self._flush_loop, name="mcap-flush", daemon=True)
            self._flusher.start()

    # -- context manager ---------------------------------------------------------------
    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, *exc_info: Any) -> None:
        self.close()

    # -- setup (fails loudly: these are programming errors) -----------------------------
    def add_channel(
        self,
        topic: str,
        message_class: type[Message],
        metadata: Mapping[str, str] | None = None,
    ) -> int:
        """Register ``topic`` (a Zenoh key expression) carrying ``message_class``; returns
        its MCAP channel id. Registering the same topic and class again returns the same id."""
        name = schema_name(message_class)
        with self._lock:
            self._check_open()
            existing = self._channels.get(topic)
            if existing is not None:
                if schema_name(existing[1]) != name:
                    raise ValueError(
                        f"topic {topic!r} is already recorded as {schema_name(existing[1])}, not {name}"
                    )
                return existing[0]
            schema_id = self._schema_ids.get(name)
            if schema_id is None:
                schema_id = self._writer.register_schema(
                    name=name, encoding="protobuf", data=file_descriptor_set(message_class)
                )
                self._schema_ids[name] = schema_id
            channel_id = self._writer.register_channel(
                topic=topic,
                message_encoding="protobuf",
                schema_id=schema_id,
                metadata=dict(metadata or {}),
            )
            self._channels[topic] = (channel_id, message_class, message_class())
            return channel_id

    @property
    def topics(self) -> dict[str, int]:
        """Topic -> channel id of every registered channel."""
        return {topic: ids[0] for topic, ids in self._channels.items()}

    # -- the hot path -------------------------------------------------------------------
    def write(
        self,
        topic: str,
        payload: bytes,
        log_time_ns: int,
        publish_time_ns: int,
        sequence: int = 0,
    ) -> bool:
        """Write one serialized message verbatim. Returns False (and counts why) if it was
        not written. ``sequence`` is stored modulo 2**32 (MCAP's field is uint32)."""
        with self._lock:
            entry = self._channels.get(topic)
            if entry is None:
                return self._reject_locked("unknown_topics", f"write to unregistered topic {topic!r}")
            if type(payload) is not bytes:
                if isinstance(payload, (bytearray, memoryview)):
                    payload = bytes(payload)
                else:
                    return self._reject_locked(
                        "rejected_payloads", f"{topic}: payload is {type(payload).__name__}, not bytes"
                    )
            if self._validate:
                try:
                    entry[2].ParseFromString(payload)  # a scratch instance: no allocation
                except DecodeError as exc:
                    return self._reject_locked(
                        "rejected_payloads", f"{topic}: not a {schema_name(entry[1])}: {exc}"
                    )
            return self._append_locked(topic, entry[0], payload, log_time_ns, publish_time_ns, sequence)

    def write_trusted(self, channel_id: int, payload: bytes, log_time_ns: int, publish_time_ns: int,
                      sequence: int) -> bool:
        """write() for a trusted producer that holds the channel id (the recorder service, from Zenoh's bytes):
        no topic lookup, type check or validation; a refusal is still counted, never raised."""
        with self._lock:
            return self._append_locked(None, channel_id, payload, log_time_ns, publish_time_ns, sequence)

    def write_frames(self, frames: list[tuple[int, bytes, int, int, int]], channel_ids: list[int]) -> int:
        """Write a batch of (channel index, payload, log ns, publish ns, sequence) from a trusted
        producer (our own encoders): one lock and one flush check for the batch, no per-message
        validation. `channel_ids[index]` maps the producer's index to this file's channel id.
        Returns the number written; a failure is counted like write()'s, never raised."""
        with self._lock:
            if self._closed:
                self._count_error("write_errors", "write after close")
                return 0
            add = self._writer.add_message
            written = 0
            try:
                for index, payload, log_ns, pub_ns, seq in frames:
                    add(channel_ids[index], log_ns, payload, pub_ns, seq & _UINT32_MASK)
                    written += 1
                    self.stats.payload_bytes_written += len(payload)
            except Exception as exc:  # telemetry must not stop the caller's loop
                if self._strict:
                    raise
                self._count_error("write_errors", f"batch: {type(exc).__name__}: {exc}")
            self.stats.messages_written += written
            now = self._clock()
            if now - self._last_flush >= self._flush_interval_s:
                self._safe_flush_locked()
                self._last_flush = now
            return written

    def maybe_flush(self) -> bool:
        """Flush if ``flush_interval_s`` has passed since the last flush; True if it did. With
        background_flush the chunk is taken under the writers' lock and compressed and written after."""
        with self._lock:
            if self._closed:
                return False
            now = self._clock()
            if now - self._last_flush < self._flush_interval_s:
                return False
            self._last_flush = now
            if not self._flush_off_lock:  # a writer may close a full chunk itself: all under _lock
                self._safe_flush_locked()
                return True
            sealed = self._writer.seal_chunk()
            self._io_lock.acquire()  # before _lock goes: chunks reach the stream in the order they were sealed
        try:
            error = self._write_sealed(sealed)
        finally:
            self._io_lock.release()
        if error is not None:
            with self._lock:
                self._count_error("write_errors", error)
        return True

    def flush(self) -> None:
        """Close the chunk in progress and flush the file object to the OS now."""
        with self._lock:
            if not self._closed:
                self._safe_flush_locked()
                self._last_flush = self._clock()

    # -- other records ------------------------------------------------------------------
    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Add an MCAP Metadata record (e.g. ``hil.session``), flushed to the OS at once."""
        bad = [k for k, v in data.items() if not (isinstance(k, str) and isinstance(v, str))]
        if bad:
            raise TypeError(f"metadata {name!r}: keys and values must be str, bad keys {bad!r}")
        with self._lock:
            self._check_open()
            with self._io_lock:
                if self.stats.failure:
                    return
                try:
                    self._writer.add_metadata(name, dict(data))
                except OSError as exc:
                    self._fail(exc)
                    return
            self._safe_flush_locked()

    def add_attachment(
        self, name: str, data: bytes, *, media_type: str = "application/octet-stream",
        log_time_ns: int | None = None, create_time_ns: int = 0,
    ) -> None:
        """Add an MCAP Attachment (a config file, a plot...), flushed to the OS at once."""
        with self._lock:
            self._check_open()
            with self._io_lock:
                if self.stats.failure:
                    return
                try:
                    self._writer.add_attachment(
                        create_time=create_time_ns,
                        log_time=time.time_ns() if log_time_ns is None else log_time_ns,
                        name=name,
                        media_type=media_type,
                        data=bytes(data),
                    )
                except OSError as exc:
                    self._fail(exc)
                    return
            self._safe_flush_locked()

    # -- closing --------------------------------------------------------------------------
    def close(self) -> RecorderStats:
        """Write the summary and indexes and close the file; idempotent. Returns the stats."""
        if self._flusher is not None:
            self._stop_flusher.set()
            self._flusher.join()
            self._flusher = None
        with self._lock:
            if self._closed:
                return self.stats
            self._closed = True
            with self._io_lock:
                if not self.stats.failure:
                    try:
                        self._writer.flush()  # the last chunk first: a disk too full for the summary keeps it
                        self._good_end = self._writer.position
                        self._writer.finish()
                        self._stream.flush()
                        if self._fsync:
                            os.fsync(self._stream.fileno())
                    except OSError as exc:  # no room for the summary: the file ends at its last whole chunk
                        self._fail(exc)
                if self._owns_stream and not self._stream.closed:
                    self._stream.close()
        if any((self.stats.rejected_payloads, self.stats.rejected_times,
                self.stats.unknown_topics, self.stats.write_errors)):
            _log.warning("recorder closed with rejected/failed writes: %s", self.stats)
        return self.stats

    @property
    def closed(self) -> bool:
        return self._closed

    # -- internals --------------------------------------------------------------------------
    def _check_open(self) -> None:
        if self._closed:
            raise RecorderClosed("the recorder is closed")

    def _flush_locked(self) -> None:
        with self._io_lock:  # a flusher's chunk in progress first
            if self.stats.failure:
                return
            try:
                self._writer.flush()  # closes the chunk, writes it and flushes the file object
                if self._fsync:
                    os.fsync(self._stream.fileno())
            except OSError as exc:
                self._fail(exc)
                return
            self._good_end = self._writer.position
            self.stats.flushes += 1
            self._check_file()

    def _check_file(self) -> None:
        """Once a second: is the path still this file? A removed or replaced file (its directory deleted,
        a clean-up job) takes every write without an error, into a file nobody will find."""
        now = self._clock()
        if self._path is None or now - self._checked_at < FILE_CHECK_S:
            return
        self._checked_at = now
        try:
            same = os.path.samestat(os.stat(self._path), os.fstat(self._stream.fileno()))
        except OSError:
            same = False
        if not same:
            self._fail(FileNotFoundError(errno.ENOENT, f"{self._path} was removed or replaced while recording"))
    def _fail(self, exc: OSError) -> None:
        """Under _io_lock: the disk refused (full, failing, gone). Cut the file back to its last whole
        record, so that it reads back up to the failure, and write nothing more to it; the owner sees
        stats.failure and says so (the recorder service publishes recording_failed)."""
        if self.stats.failure:
            return
        self.stats.failure = f"{errno.errorcode.get(exc.errno, type(exc).__name__)}: {exc.strerror or exc}"
        self._count_error("write_errors", f"recording failed: {self.stats.failure}")
        if self._owns_stream:
            try:
                os.ftruncate(self._stream.fileno(), self._good_end)
            except OSError:
                pass  # the file's directory or device is gone: nothing left to cut
            try:
                self._stream.close()
            except OSError:
                pass

    def _write_sealed(self, sealed) -> str | None:
        """Under _io_lock alone: write a sealed chunk (if any), flush; the error, if one (strict: raised)."""
        if self.stats.failure:
            return None  # counted once, when it failed
        try:
            if sealed is not None:
                self._writer.write_chunk(sealed)
            self._stream.flush()
            if self._fsync:
                os.fsync(self._stream.fileno())
            self._good_end = self._writer.position
            self.stats.flushes += 1
            self._check_file()
        except OSError as exc:
            self._fail(exc)
            return None
        except Exception as exc:  # an I/O error must not stop the flusher
            if self._strict:
                raise
            return f"flush: {type(exc).__name__}: {exc}"
        return None

    def _append_locked(self, topic: str | None, channel_id: int, payload: bytes, log_time_ns: int,
                       publish_time_ns: int, sequence: int) -> bool:
        """One message into the chunk, counted; a refusal counted too, never raised (strict: raised)."""
        if self._closed:
            return self._reject_locked("write_errors", "write after close")
        if self.stats.failure:
            return False  # counted once, when the disk refused
        try:  # ChunkWriter checks every field before it appends a byte: a refusal leaves the chunk whole
            self._writer.add_message(channel_id, log_time_ns, payload, publish_time_ns, int(sequence) & _UINT32_MASK)
        except OSError as exc:  # a full chunk written here (no flusher) and the disk refused it
            self._fail(exc)
            return False
        except Exception as exc:  # telemetry must not stop the caller's loop
            what = topic or f"channel {channel_id}"  # named only when refused: no string per message
            if not _is_uint64(log_time_ns) or not _is_uint64(publish_time_ns):
                return self._reject_locked(
                    "rejected_times", f"{what}: times must be uint64 ns, got {log_time_ns!r}, {publish_time_ns!r}")
            if self._strict:
                raise
            self._count_error("write_errors", f"{what}: {type(exc).__name__}: {exc}")
            return False
        stats = self.stats
        stats.messages_written += 1
        stats.payload_bytes_written += len(payload)
        if self._flusher is None:  # else the flusher thread keeps the bound (no clock read per message)
            now = self._clock()
            if now - self._last_flush >= self._flush_interval_s:
                self._safe_flush_locked()
                self._last_flush = now
        return True

    def _safe_flush_locked(self) -> None:
        try:
            self._flush_locked()
        except Exception as exc:  # an I/O error must not stop the caller's loop
            if self._strict:
                raise
            self._count_error("write_errors", f"flush: {type(exc).__name__}: {exc}")

    def _flush_loop(self) -> None:
        while not self._stop_flusher.wait(self._flush_interval_s):
            self.maybe_flush()

    def _reject_locked(self, counter: str, why: str) -> bool:
        if self._strict:
            raise ValueError(why)
        self._count_error(counter, why)
        return False

    def _count_error(self, counter: str, why: str) -> None:
        first = getattr(self.stats, counter) == 0
        setattr(self.stats, counter, getattr(self.stats, counter) + 1)
        self.stats.last_error = why
        if first:
            _log.warning("recorder: %s (further ones only counted)", why)
