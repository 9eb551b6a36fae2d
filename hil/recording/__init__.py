"""Recording: write every stream of a session into one MCAP file, read it back, recover it.

- :class:`McapRecorder` writes Zenoh payloads verbatim, with a bounded-loss flush policy,
  through :class:`hil.recording.chunk_writer.ChunkWriter` (mcap's file layout, byte for byte,
  with a message path of one struct pack).
- :func:`open_recording` reads a recording (complete or torn) as named numpy columns.
- :func:`recover` rewrites a file torn by ``kill -9`` as a complete, indexed MCAP.
"""

from hil.recording.reader import ChannelInfo, Recording, Stream, open_recording
from hil.recording.recover import RecoverResult, recover
from hil.recording.writer import McapRecorder, RecorderClosed, RecorderStats

__all__ = [
    "McapRecorder", "RecorderStats", "RecorderClosed",
    "open_recording", "Recording", "Stream", "ChannelInfo",
    "recover", "RecoverResult",
]
