"""Hostile inputs on every key the services subscribe to, through a real Zenoh session of a real-time run.

The payloads: bytes of no schema, every other stream's message, our own stream's message
with NaN/Inf or out-of-range values or wrong shapes, a huge message, replayed and reordered sequence numbers,
payloads of another session or another boot (one a well-formed command of the current session time from
another controller process), each on every input key (the bytes drawn by a seeded
generator, hil.testing.hostile, which benchmarks.hostile_inputs sends 10 000 times a key; the input checks
alone take Hypothesis-drawn bytes below). Afterwards: no service crashed, every rejection is counted in
its service's health and said at most about once a second, the adapter applied no hostile command, the
session's own senders' samples are all in the file, and what the recorder refused is kept apart (its own
channel) so that the independent mcap reader decodes every message of every channel.
"""
from __future__ import annotations

import random

import pytest
import zenoh
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from hil.recording.reader import open_recording
from hil.testing import hostile
from hil.transport.config import ZenohEndpoints, make_zenoh_config
from test_realtime_support import sessions  # noqa: F401  (fixture)

pytestmark = pytest.mark.slow
SESSION = "local"


@pytest.mark.parametrize("seed", [7])
def test_hostile_payloads_on_every_input_crash_nothing_and_are_never_applied(tmp_path, free_port, sessions, seed):
    """Every hostile kind on every input key (8 x 17), in a shuffled order, while the session runs."""
    out = tmp_path / "hostile.mcap"
    s = sessions(free_port(), out, duration_s=6.0)
    intruder = zenoh.open(make_zenoh_config(ZenohEndpoints(mode="client", connect=(s.endpoint,))))
    try:
        # BLOCK: none is dropped on the way, so each service must count every one it refuses
        pubs = {k: intruder.declare_publisher(f"hil/{SESSION}/{k}", congestion_control=zenoh.CongestionControl.BLOCK)
                for k in hostile.INPUT_KEYS}
        s.wait_running(until_t_s=1.5)
        # Drawn as sent: the command of another boot carries the session time of its sending.
        (flood,) = hostile.rounds(random.Random(seed), 1, now_s=hostile.session_clock("".join(s.stdout)))
        sent = []
        for key, payload in flood:
            pubs[key].put(payload)
            sent.append((key, payload))
        code = s.finish(60)
    finally:
        intruder.close()
    tally = hostile.tally(sent)
    said = "".join(s.stdout) + s.stderr
    assert not hostile.crash_lines(said), said  # no service crashed
    assert code in (0, 1), said
    rec = open_recording(out)
    assert not rec.damaged, rec.damage_lines()
    d = hostile.digest(rec, SESSION)
    assert d.hostile_applied == 0  # no hostile command ever applied, not even the fresh one of another boot
    # The session's own senders: every sample, in order (the intruder's are apart or refused).
    for stream in ("plant/state", "plant/measurement"):
        own = d.own_seqs(stream)
        assert own == list(range(len(own))) and len(own) > 1000, stream
    # Refusals are counted in health, and said in a bounded number of events.
    assert d.rejected_inputs["plant"] > 0
    for service in hostile.SERVICES:  # each one it had to refuse (hil.testing.hostile.refused_by)
        assert d.rejected_inputs[service] >= tally.to_refuse[service], (service, d.rejected_inputs, tally.to_refuse)
    refusals = [e for e in d.events if e.kind == "invalid_input"]
    # (hil.messages.throttle: a burst of 5 per service, then one per second of session time)
    assert refusals and len(refusals) <= 4 * (5 + 6), [e.detail for e in refusals]
    # What the recorder refused is kept apart, and the independent reader decodes every message.
    assert d.kept_apart > 0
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
