"""Hostile inputs on every key the services subscribe to, through a real Zenoh session of a real-time run.

The payloads: bytes of no schema, every other stream's message, our own stream's message
with NaN/Inf or out-of-range values or wrong shapes, a huge message, replayed and reordered sequence numbers,
payloads of another session or another boot, each on every input key (the bytes drawn by a seeded
generator; the input checks alone take Hypothesis-drawn bytes below). Afterwards: no service crashed, every rejection is counted in
its service's health and said at most about once a second, the adapter applied no hostile command, the
session's own senders' samples are all in the file, and what the recorder refused is kept apart (its own
channel) so that the independent mcap reader decodes every message of every channel.
"""
from __future__ import annotations

import math
import random
import time

import pytest
import zenoh
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from hil.messages import PlantMeasurement, PlatformState, ValveCommand, make_header
from hil.messages.heave_hil_pb2 import Health, Setpoint, Tick
from hil.recording.reader import open_recording
from hil.transport.config import ZenohEndpoints, make_zenoh_config
from test_realtime_support import sessions  # noqa: F401  (fixture)

pytestmark = pytest.mark.slow
SESSION = "local"
HOSTILE_U = 0.7771  # a valve value no controller of this scenario sends: found in plant/state only if applied
# Every key a service of the session subscribes to (the adapter, the controller, the platform, the recorder).
INPUT_KEYS = ("controller/command", "platform/state", "plant/measurement", "lockstep/tick", "runner/start",
              "plant/health", "events", "viz/crane")


def _command(seq: int, u, stream: str = "controller/command", boot: str = "intruder") -> bytes:
    return ValveCommand(header=make_header(1.0, seq, boot, time.time_ns(), stream=stream), u=u,
                        measurement_seq=seq).SerializeToString()


def hostile_payloads(rng: random.Random) -> list[bytes]:
    """One payload of every hostile kind (random where the kind has a value to draw)."""
    return [
        rng.randbytes(rng.randint(0, 64)),  # bytes of no schema
        b"\x0a\x7f" + bytes(rng.randint(0, 40)),  # a header cut short
        _command(rng.randint(0, 5000), [HOSTILE_U] * 3),  # a replayed or reordered seq
        _command(1, [math.nan, 0.0, 0.0]),
        _command(2, [math.inf, HOSTILE_U, 0.0]),
        _command(3, [rng.uniform(1.01, 1e6), 0.0, 0.0]),  # out of range
        _command(4, [HOSTILE_U]),  # a wrong shape
        _command(5, [HOSTILE_U] * 3, stream="platform/state"),  # names another stream
        _command(6, [HOSTILE_U] * 3, boot="another-session-boot"),
        PlatformState(header=make_header(1.0, 9, "x", 1, stream="platform/state"), heave=rng.choice([math.nan, 1e9]),
                      leg_length=[1.7] * 6).SerializeToString(),
        PlatformState(header=make_header(1.0, 9, "x", 1, stream="platform/state")).SerializeToString(),  # no legs
        PlantMeasurement(header=make_header(1.0, 3, "x", 1, stream="controller/command"),
                         joint_angle=[rng.uniform(-9, 9)] * 2).SerializeToString(),
        Tick(tick=10**9, ticks_total=1, phase=rng.choice(["start", "done", "aborted", "x"])).SerializeToString(),
        Health(service="plant").SerializeToString(),
        Setpoint().SerializeToString(),
        bytes(1_000_000),  # huge
    ]


@pytest.mark.parametrize("seed", [7])
def test_hostile_payloads_on_every_input_crash_nothing_and_are_never_applied(tmp_path, free_port, sessions, seed):
    """Every hostile kind on every input key (8 x 16), in a shuffled order, while the session runs."""
    rng = random.Random(seed)
    flood = [(key, payload) for key in INPUT_KEYS for payload in hostile_payloads(rng)]
    rng.shuffle(flood)
    out = tmp_path / "hostile.mcap"
    s = sessions(free_port(), out, duration_s=6.0)
    intruder = zenoh.open(make_zenoh_config(ZenohEndpoints(mode="client", connect=(s.endpoint,))))
    try:
        pubs = {k: intruder.declare_publisher(f"hil/{SESSION}/{k}") for k in INPUT_KEYS}
        s.wait_running(until_t_s=1.5)
        for key, payload in flood:
            pubs[key].put(payload)
        code = s.finish(60)
    finally:
        intruder.close()
    said = "".join(s.stdout) + s.stderr
    assert "exited with" not in said and "Traceback" not in said, said  # no service crashed
    assert code in (0, 1), said
    rec = open_recording(out)
    assert not rec.damaged, rec.damage_lines()
    state = rec.stream(f"hil/{SESSION}/plant/state")
    assert not any(HOSTILE_U in tuple(u) for u in state["u_applied"])  # no hostile command ever applied
    # The session's own senders: every sample, in order (the intruder's are apart or refused).
    for stream in ("plant/state", "plant/measurement"):
        got = rec.stream(f"hil/{SESSION}/{stream}")
        own = sorted(int(q) for q, b in zip(got["header.seq"], got["header.boot"]) if b != "intruder")
        assert own == list(range(len(own))) and len(own) > 1000, stream
    # Refusals are counted in health, and said in a bounded number of events.
    health = rec.stream(f"hil/{SESSION}/plant/health")
    assert int(max(health["rejected_inputs"])) > 0
    refusals = [e for e in rec.stream(f"hil/{SESSION}/events") if e.kind == "invalid_input"]
    # (hil.messages.throttle: a burst of 5 per service, then one per second of session time)
    assert refusals and len(refusals) <= 4 * (5 + 6), [e.detail for e in refusals]
    # What the recorder refused is kept apart, and the independent reader decodes every message.
    assert len(rec.stream(f"hil/{SESSION}/recorder/rejected")) > 0
    with open(out, "rb") as f:
        decoded = sum(1 for _ in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    assert decoded == rec.message_count


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=200), st.sampled_from(["controller/command", "platform/state", "plant/measurement"]))
def test_any_bytes_on_a_control_input_are_refused_with_a_reason_never_raised_otherwise(payload, stream):
    """The input checks themselves: whatever the bytes, a BadInput naming what is wrong, or the message."""
    from hil.messages import codec

    cmd, mseq = codec.command_in(payload)
    assert mseq < 0 or cmd.schema_error == "" and cmd.u is not None
    for check in (codec.platform_in, codec.measurement_in):
        try:
            check(payload)
        except codec.BadInput as exc:
            assert str(exc)
