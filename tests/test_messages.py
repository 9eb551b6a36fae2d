"""hil.messages: generated code, FileDescriptorSets, name resolution, helpers."""

import pathlib
import re
import subprocess
import sys

import pytest
from google.protobuf import descriptor_pool, message_factory
from google.protobuf.descriptor_pb2 import FileDescriptorSet

from hil import messages
from hil.messages import (
    EventKind,
    FrameTransform,
    Log,
    PlantState,
    SceneUpdate,
    UnknownMessageType,
    event_to_log,
    file_descriptor_set,
    make_header,
    message_class_by_name,
    schema_name,
)

REPO = pathlib.Path(__file__).resolve().parents[1]
ALL_TYPES = messages.OUR_MESSAGE_TYPES + messages.FOXGLOVE_MESSAGE_TYPES


def test_generated_code_matches_the_proto(tmp_path):
    subprocess.run(
        [sys.executable, "-m", "grpc_tools.protoc", "-I", str(REPO), f"--python_out={tmp_path}",
         str(REPO / "hil/messages/heave_hil.proto")],
        check=True,
    )
    fresh = (tmp_path / "hil/messages/heave_hil_pb2.py").read_text()
    committed = (REPO / "hil/messages/heave_hil_pb2.py").read_text()
    assert fresh == committed, "heave_hil_pb2.py is stale: run tools/gen_protos.sh"


@pytest.mark.parametrize("cls", ALL_TYPES, ids=lambda c: c.DESCRIPTOR.full_name)
def test_file_descriptor_set_lists_dependencies_first(cls):
    fds = FileDescriptorSet.FromString(file_descriptor_set(cls))
    names = [f.name for f in fds.file]
    assert names[-1] == cls.DESCRIPTOR.file.name
    assert len(names) == len(set(names))
    for index, proto in enumerate(fds.file):
        assert set(proto.dependency) <= set(names[:index])


@pytest.mark.parametrize("cls", ALL_TYPES, ids=lambda c: c.DESCRIPTOR.full_name)
def test_file_descriptor_set_builds_the_type_in_an_empty_pool(cls):
    pool = descriptor_pool.DescriptorPool()
    for proto in FileDescriptorSet.FromString(file_descriptor_set(cls)).file:
        pool.Add(proto)
    rebuilt = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name(cls)))
    assert rebuilt is not cls
    assert [f.name for f in rebuilt.DESCRIPTOR.fields] == [f.name for f in cls.DESCRIPTOR.fields]


def test_file_descriptor_set_accepts_an_instance():
    assert file_descriptor_set(PlantState()) == file_descriptor_set(PlantState)


@pytest.mark.parametrize(
    "name, cls",
    [("heave_hil.PlantState", PlantState), ("foxglove.Log", Log),
     ("foxglove.FrameTransform", FrameTransform), ("foxglove.SceneUpdate", SceneUpdate)],
)
def test_message_class_by_name_known(name, cls):
    assert message_class_by_name(name) is cls
    assert schema_name(cls) == name


def test_message_class_by_name_imports_other_foxglove_types():
    assert message_class_by_name("foxglove.PoseInFrame").DESCRIPTOR.full_name == "foxglove.PoseInFrame"
    assert message_class_by_name("google.protobuf.Timestamp").DESCRIPTOR.full_name == "google.protobuf.Timestamp"


def test_message_class_by_name_unknown():
    with pytest.raises(UnknownMessageType, match="no protobuf message class named 'heave_hil.Nope'"):
        message_class_by_name("heave_hil.Nope")
    with pytest.raises(KeyError):
        message_class_by_name("foxglove.NotAType")


def test_make_header():
    header = make_header(1.25, 7, "run-a", 1_700_000_000_123_456_789)
    assert (header.t, header.seq, header.boot, header.publish_time_ns) == (1.25, 7, "run-a", 1_700_000_000_123_456_789)


def test_event_kinds_are_documented_in_the_proto():
    proto = (REPO / "hil/messages/heave_hil.proto").read_text()
    for kind in EventKind:
        assert f'"{kind.value}"' in proto


@pytest.mark.parametrize(
    "kind, level", [(EventKind.SAFE_ENTERED, Log.ERROR), (EventKind.SEQ_GAP, Log.WARNING), (EventKind.ARMED, Log.INFO)]
)
def test_event_to_log(kind, level):
    event = messages.Event(header=make_header(2.0, 3, "b", 1_500_000_000_250_000_000), source="plant",
                           kind=kind, detail="why")
    log = event_to_log(event)
    assert log.level == level
    assert log.name == "plant"
    assert log.message == f"{kind.value}: why"
    assert log.timestamp.ToNanoseconds() == 1_500_000_000_250_000_000


def _sample_payloads() -> dict[str, bytes]:
    """One payload of every recorded stream of ours, as its sender puts it (its header names it)."""
    from hil.transport import keys

    out = {}
    for spec in keys.STREAMS:
        name = f"{spec.service}/{spec.stream}" if spec.service else spec.stream
        if not spec.message_type.startswith("heave_hil.") or "<" in name or spec.service == keys.EACH_SERVICE:
            continue
        cls = messages.message_class_by_name(spec.message_type)
        msg = cls()
        if "header" in cls.DESCRIPTOR.fields_by_name:
            msg.header.CopyFrom(messages.make_header(1.0, 7, "b", 1, stream=name))
        for field, n in (("u", 3), ("leg_length", 6), ("position", 3), ("orientation_rpy", 3),
                         ("velocity", 6), ("acceleration", 6)):
            if field in cls.DESCRIPTOR.fields_by_name:
                getattr(msg, field).extend([0.0] * n)
        out[name] = msg.SerializeToString()
    return out


def test_every_streams_payload_on_every_control_input_is_refused_unless_it_is_that_stream():
    """A payload is taken only for the stream its header names: whatever its shape, another stream's
    message on controller/command, platform/state or plant/measurement is refused, never applied."""
    from hil.messages import codec

    payloads = _sample_payloads()
    assert {"controller/command", "platform/state", "plant/measurement", "events"} <= set(payloads)
    for name, payload in payloads.items():
        cmd, mseq = codec.command_in(payload)
        assert (mseq >= 0) == (name == "controller/command"), (name, cmd)
        if name != "controller/command":
            assert cmd.schema_error.startswith("not a controller/command"), (name, cmd)
        for check, stream in ((codec.platform_in, "platform/state"), (codec.measurement_in, "plant/measurement")):
            if name == stream:
                check(payload)
            else:
                with pytest.raises(codec.BadInput, match="names stream|no header parses|names no stream"):
                    check(payload)
    legless = messages.PlatformState(header=messages.make_header(1.0, 1, "b", 1, stream="platform/state"))
    with pytest.raises(codec.BadInput, match="leg_length has 0 elements, expected 6"):
        codec.platform_in(legless.SerializeToString())
    nan = messages.PlatformState.FromString(payloads["platform/state"])
    nan.heave = float("nan")
    with pytest.raises(codec.BadInput, match="heave = nan is not finite"):
        codec.platform_in(nan.SerializeToString())


def test_a_header_prefix_and_a_stream_field_are_the_whole_header():
    from hil.messages import codec

    for stream in ("controller/command", "events", "platform/state"):
        assert codec.header_prefix(0.25, 3, "boot", 99) + codec.stream_field(stream) == codec.header(
            0.25, 3, "boot", 99, stream)
    assert messages.Header.FromString(codec.header(0.25, 3, "boot", 99, "events")).stream == "events"


def test_the_event_throttle_lets_a_burst_out_then_one_per_second_of_session_time():
    from hil.messages.throttle import EventThrottle

    th = EventThrottle(every_s=1.0, burst=3)
    said = [t for t in (0.0, 0.1, 0.2, 0.3, 0.4, 1.0, 1.3, 2.5, 2.6) if th.admit("invalid_input", t)]
    assert said == [0.0, 0.1, 0.2, 1.0, 2.5]  # 3 at once, then one token per second
    assert th.held == 4 and all(th.admit("safe_entered", 0.0) for _ in range(10))  # other kinds: never held
    losses = EventThrottle(every_s=1.0, burst=3)  # the recorder's losses under scattered drops: the same bucket
    assert sum(losses.admit("recording_loss", 0.01 * i) for i in range(100)) == 3  # 100 gaps in its first second


def test_a_platform_state_beyond_what_its_platform_can_do_is_refused_naming_the_dof():
    """platform_in with the platform's limits: anything up to BEYOND_ENVELOPE_FACTOR x a limit is taken (every
    motion a generator publishes was checked against the envelope), anything past it is a sender's fault."""
    from hil.messages import codec
    from platform_motion.envelope import EM1500_ENVELOPE

    limits, f = EM1500_ENVELOPE.limits(), codec.BEYOND_ENVELOPE_FACTOR

    def state(**fields) -> bytes:
        msg = messages.PlatformState(header=messages.make_header(1.0, 1, "b", 1, stream="platform/state"),
                                     position=[0.0] * 3, orientation_rpy=[0.0] * 3, velocity=[0.0] * 6,
                                     acceleration=[0.0] * 6, leg_length=[1.0] * 6)
        for name, value in fields.items():
            if isinstance(value, tuple):
                getattr(msg, name)[value[0]] = value[1]
            else:
                setattr(msg, name, value)
        return msg.SerializeToString()

    at_limit = state(position=(2, 0.3), orientation_rpy=(1, limits[4].position), velocity=(0, 0.4),
                     acceleration=(5, 1.5), heave=0.3, heave_rate=0.5, heave_accel=2.5)
    assert codec.platform_in(at_limit, limits=limits).position[2] == 0.3
    for fields, why in (({"position": (2, 1.01 * f * 0.3)}, "heave position 0.4545 m is beyond 1.5 x"),
                        ({"orientation_rpy": (1, -1.0)}, "pitch position -1 rad"),
                        ({"velocity": (3, 2.0)}, "roll velocity 2 rad/s"),
                        ({"acceleration": (0, 1e6)}, "surge acceleration 1e+06 m/s^2"),
                        ({"heave": 1e3}, "heave 1000 m is beyond"), ({"heave_rate": -0.8}, "heave_rate -0.8 m/s")):
        bad = state(**fields)
        with pytest.raises(codec.BadInput, match=re.escape(why)):
            codec.platform_in(bad, limits=limits)
        codec.platform_in(bad)  # without limits: shape and finiteness only
