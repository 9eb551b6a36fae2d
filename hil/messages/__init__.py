"""Protobuf message types of heave-hil, and the schema helpers MCAP needs.

Our own messages live in ``heave_hil.proto`` (package ``heave_hil``; every one has a
``Header``); the visual streams use Foxglove's well-known schemas unchanged
(``foxglove.FrameTransform``, ``foxglove.Log``, ``foxglove.SceneUpdate``) and carry no
header of ours. Which topic carries which type is the lead's table, not this module's.
"""

from __future__ import annotations

import enum
import functools
import importlib
from typing import Any

from google.protobuf import descriptor_pool, message_factory
from google.protobuf.descriptor_pb2 import FileDescriptorSet
from google.protobuf.message import Message

from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

from hil.messages.heave_hil_pb2 import (
    ControllerStatus,
    Event,
    Header,
    Health,
    PlantMeasurement,
    PlantState,
    PlatformState,
    ValveCommand,
)

# Bump on any change of heave_hil.proto; recorded in the MCAP metadata by the lead.
SCHEMA_VERSION = 6  # 5: Header.stream; 6: PlantMeasurement.mru

OUR_MESSAGE_TYPES: tuple[type[Message], ...] = (
    Header,
    PlantState,
    PlantMeasurement,
    PlatformState,
    ValveCommand,
    ControllerStatus,
    Health,
    Event,
)
FOXGLOVE_MESSAGE_TYPES: tuple[type[Message], ...] = (FrameTransform, Log, SceneUpdate)

_KNOWN_BY_NAME: dict[str, type[Message]] = {
    cls.DESCRIPTOR.full_name: cls for cls in OUR_MESSAGE_TYPES + FOXGLOVE_MESSAGE_TYPES
}


class UnknownMessageType(KeyError):
    """No message class of that full protobuf name is known here."""


class EventKind(enum.StrEnum):
    """The values of ``Event.kind`` (a string on the wire, so old readers keep working)."""

    ARMED = "armed"                      # operator armed the adapter (integrators reset)
    DISARMED = "disarmed"
    SAFE_ENTERED = "safe_entered"        # adapter went SAFE; detail says why
    ESTOP = "estop"
    STALE_COMMAND = "stale_command"      # command t older than N control periods
    INVALID_INPUT = "invalid_input"      # NaN / out of range / wrong type
    LIMIT = "limit"                      # joint, pressure or workspace limit reached
    LIVELINESS_LOST = "liveliness_lost"  # a peer's liveliness token vanished
    DEADLINE_MISSED = "deadline_missed"  # command did not reach the plant in its period
    SEQ_GAP = "seq_gap"                  # header.seq jumped on an input stream
    PROFILE_STARTED = "profile_started"
    PROFILE_ENDED = "profile_ended"
    PROFILE_CANCELLED = "profile_cancelled"
    INJECT_ACCEPTED = "inject_accepted"  # a profile injection validated and scheduled; detail has the spec
    INJECT_REFUSED = "inject_refused"    # ... refused; detail says why and has the spec
    FAULT = "fault"                      # a scenario's planned fault (stream, sensor, kill) began or ended
    LOCKSTEP_TIMEOUT = "lockstep_timeout"
    SERVICE_STARTED = "service_started"
    SERVICE_STOPPED = "service_stopped"
    RECORDER_DROP = "recorder_drop"
    CLOCK_OFFSET = "clock_offset"        # a measured clock offset to another host
    CLOCK_ALARM = "clock_alarm"          # a sender's clock-offset uncertainty passed the recorder's threshold (or came back)
    RECORDING_LOSS = "recording_loss"    # samples the recorder could not recover after a cut; detail has interval and count
    RECORDING_FAILED = "recording_failed"  # the disk refused the file (full, failing, gone); detail: why, what it holds
    INFO = "info"


_EVENT_LOG_LEVEL: dict[str, int] = {
    EventKind.SAFE_ENTERED: Log.ERROR,
    EventKind.RECORDING_FAILED: Log.ERROR,
    EventKind.ESTOP: Log.ERROR,
    EventKind.LOCKSTEP_TIMEOUT: Log.ERROR,
    EventKind.STALE_COMMAND: Log.WARNING,
    EventKind.INVALID_INPUT: Log.WARNING,
    EventKind.LIMIT: Log.WARNING,
    EventKind.LIVELINESS_LOST: Log.WARNING,
    EventKind.DEADLINE_MISSED: Log.WARNING,
    EventKind.SEQ_GAP: Log.WARNING,
    EventKind.RECORDER_DROP: Log.WARNING,
    EventKind.CLOCK_ALARM: Log.WARNING,
    EventKind.RECORDING_LOSS: Log.ERROR,
    EventKind.INJECT_REFUSED: Log.WARNING,
    EventKind.FAULT: Log.WARNING,
}


def make_header(t: float, seq: int, boot: str, publish_time_ns: int, stream: str = "") -> Header:
    """A Header: session time ``t`` (s), ``seq`` (from 0 per stream and run), ``boot``
    (the sender's run id), ``publish_time_ns`` (sender's wall clock, Unix ns) and ``stream``
    ("<service>/<stream>", which control-path inputs check; empty: not for one)."""
    return Header(t=t, seq=seq, boot=boot, publish_time_ns=publish_time_ns, stream=stream)


def schema_name(message_class: type[Message] | Message) -> str:
    """The MCAP schema name of a message class: its full protobuf name."""
    return message_class.DESCRIPTOR.full_name


@functools.cache
def _file_descriptor_set_cached(message_class: type[Message]) -> bytes:
    fds = FileDescriptorSet()
    seen: set[str] = set()

    def add(file_descriptor: Any) -> None:
        # Dependencies first, each once, so a reader can add them to a pool in order.
        if file_descriptor.name in seen:
            return
        seen.add(file_descriptor.name)
        for dependency in file_descriptor.dependencies:
            add(dependency)
        file_descriptor.CopyToProto(fds.file.add())

    add(message_class.DESCRIPTOR.file)
    return fds.SerializeToString(deterministic=True)


def file_descriptor_set(message_class: type[Message] | Message) -> bytes:
    """Serialized FileDescriptorSet of the message's file and all its transitive
    dependencies (dependencies first): the data of an MCAP ``protobuf`` schema."""
    if isinstance(message_class, Message):
        message_class = type(message_class)
    return _file_descriptor_set_cached(message_class)


def message_class_by_name(full_name: str) -> type[Message]:
    """Resolve a full protobuf name (``heave_hil.PlantState``, ``foxglove.Log``,
    ``google.protobuf.Timestamp``, ...) to its generated class."""
    cls = _KNOWN_BY_NAME.get(full_name)
    if cls is not None:
        return cls
    package, _, short = full_name.rpartition(".")
    if package == "foxglove" and short.isidentifier():
        # foxglove_schemas_protobuf has one module per top-level type: <Name>_pb2.
        try:
            module = importlib.import_module(f"foxglove_schemas_protobuf.{short}_pb2")
        except ImportError:
            module = None
        if module is not None and hasattr(module, short):
            cls = getattr(module, short)
            _KNOWN_BY_NAME[full_name] = cls
            return cls
    try:
        descriptor = descriptor_pool.Default().FindMessageTypeByName(full_name)
    except KeyError:
        raise UnknownMessageType(
            f"no protobuf message class named {full_name!r}: expected one of heave_hil.*, "
            f"foxglove.*, or a type already imported into the default pool"
        ) from None
    cls = message_factory.GetMessageClass(descriptor)
    _KNOWN_BY_NAME[full_name] = cls
    return cls


def event_to_log(event: Event) -> Log:
    """The foxglove.Log a viewer shows for an Event (stamped with its publish time)."""
    log = Log(
        level=_EVENT_LOG_LEVEL.get(event.kind, Log.INFO),
        name=event.source,
        message=f"{event.kind}: {event.detail}" if event.detail else event.kind,
    )
    log.timestamp.FromNanoseconds(event.header.publish_time_ns)
    return log


def viz_restamped(msg: FrameTransform | SceneUpdate, t_ns: int) -> bytes:
    """A viewer's scene message (viz/platform's FrameTransform, viz/crane's SceneUpdate) with every timestamp set
    to t_ns: the recorder and the live bridge stamp them with their log time, the clock Foxglove plays them on."""
    for item in (msg,) if isinstance(msg, FrameTransform) else (*msg.entities, *msg.deletions):
        item.timestamp.FromNanoseconds(t_ns)
    return msg.SerializeToString()


__all__ = [
    "SCHEMA_VERSION",
    "OUR_MESSAGE_TYPES",
    "FOXGLOVE_MESSAGE_TYPES",
    "UnknownMessageType",
    "EventKind",
    "Header",
    "PlantState",
    "PlantMeasurement",
    "PlatformState",
    "ValveCommand",
    "ControllerStatus",
    "Health",
    "Event",
    "FrameTransform",
    "Log",
    "SceneUpdate",
    "make_header",
    "schema_name",
    "file_descriptor_set",
    "message_class_by_name",
    "event_to_log",
]
