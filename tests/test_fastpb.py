"""The fast encoders write what the generated protobuf classes read back, field for field."""
from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hil.messages import (
    ControllerStatus,
    Header,
    PlantMeasurement,
    PlantState,
    PlatformState,
    ValveCommand,
    codec,
)
from hil.messages.fastpb import EncoderShapeError, encoder, fixed_reader, varint
from hil.plant.sensors import Measurement

floats = st.floats(allow_nan=False, allow_infinity=False, width=64)
text = st.text(max_size=20)


def vec(n):
    return st.tuples(*[floats] * n)


@given(st.integers(min_value=-(2**63), max_value=2**64 - 1))
def test_varint_matches_protobuf(value):
    if value >= 0:
        assert Header.FromString(b"\x10" + varint(value)).seq == value
        assert b"\x10" + varint(value) == Header(seq=value).SerializeToString() or value == 0
    else:
        assert Header.FromString(b"\x20" + varint(value)).publish_time_ns == value
        assert b"\x20" + varint(value) == Header(publish_time_ns=value).SerializeToString()


@settings(max_examples=60)
@given(floats, st.integers(0, 2**63), text, st.integers(-(2**62), 2**62), vec(4), vec(4), vec(3), st.booleans(), text)
def test_plant_state_round_trip(t, seq, boot, pub, q, qd, u, lhv, arm):
    hdr = codec.header(t, seq, boot, pub, "plant/state")
    enc = encoder(PlantState, q=4, qd=4, tool_local=2, tool_global=2, u_applied=3, spool=3, p_piston=3,
                  cylinder_position=3, payload_global=2)
    payload = enc(hdr, q, qd, q[:2], q[2:], u, u, u, u, t, -t, 2 * t, arm, lhv, qd[:2])
    msg = PlantState.FromString(payload)
    assert (msg.header.t, msg.header.seq, msg.header.boot, msg.header.publish_time_ns) == (t, seq, boot, pub)
    assert tuple(msg.q) == q and tuple(msg.qd) == qd and tuple(msg.u_applied) == u
    assert tuple(msg.tool_local) == q[:2] and tuple(msg.payload_global) == qd[:2]
    assert (msg.heave, msg.heave_rate, msg.heave_accel) == (t, -t, 2 * t)
    assert msg.arm_state == arm and msg.load_holding_open == lhv


@settings(max_examples=40)
@given(st.tuples(st.integers(-(2**40), 2**40), st.integers(-(2**40), 2**40)), vec(2), floats, vec(3), vec(6), text,
       vec(6))
def test_measurement_round_trip(counts, angles, gyro, pressures, legs, arm, mru):
    payload = codec._plant_measurement(codec.header(0.5, 1, "b", 2, "plant/measurement"), counts, angles, gyro, gyro, angles,
                                       pressures, legs, arm, mru)
    msg = PlantMeasurement.FromString(payload)
    assert tuple(msg.encoder_counts) == counts and tuple(msg.joint_angle) == angles
    assert tuple(msg.p_piston) == pressures and tuple(msg.platform_leg_length) == legs and tuple(msg.mru) == mru
    assert msg.telescope_position == gyro and msg.arm_state == arm


def test_every_hot_message_decodes_with_the_generated_class():
    hdr = codec.header(1.25, 7, "boot", 1_797_000_000_000_000_000, "x/y")
    cmd = ValveCommand.FromString(codec._valve_command(hdr, (0.1, -0.2, 1.0), 6))
    assert tuple(cmd.u) == (0.1, -0.2, 1.0) and cmd.measurement_seq == 6 and cmd.header.seq == 7
    status = ControllerStatus.FromString(codec._controller_status(
        hdr, (1.0, 2.0), (0.1, 0.2), (0.3, 0.4, 0.5), 1.5, 2.5, 3.5, 0.01, 0.02, (1.1, 2.2), 0.9, "lqr4"))
    assert tuple(status.qd_ref) == (0.3, 0.4, 0.5) and status.valve_scale == 0.9 and status.swing_damping == "lqr4"
    plat = PlatformState.FromString(codec._platform_state(
        hdr, 0.1, 0.2, 0.3, (0.0, 0.0, 0.1), (0.0, 0.0, 0.0), (0.0,) * 6, (0.0,) * 6, (1.2,) * 6, "sine", True))
    assert plat.heave == 0.1 and tuple(plat.leg_length) == (1.2,) * 6 and plat.profile == "sine" and plat.ramping


def test_zero_values_are_written_and_read_as_zero():
    msg = ValveCommand.FromString(codec._valve_command(codec.header(0.0, 0, "", 0, "controller/command"), (0.0, 0.0, 0.0), 0))
    assert tuple(msg.u) == (0.0, 0.0, 0.0) and msg.measurement_seq == 0 and msg.header.boot == ""


def test_a_wrong_shape_is_a_programming_error():
    with pytest.raises(EncoderShapeError, match="give its length"):
        encoder(PlantState)
    with pytest.raises(EncoderShapeError, match="no fields"):
        encoder(ValveCommand, nope=3)
    enc = encoder(ValveCommand, u=3)
    with pytest.raises(Exception):
        enc(b"", (1.0, 2.0), 0)  # two values for a 3-vector


def test_nan_is_carried_not_hidden():
    msg = ValveCommand.FromString(codec._valve_command(codec.header(0.0, 0, "", 0, "controller/command"), (math.nan, 0.0, 0.0), 0))
    assert math.isnan(msg.u[0])


@settings(max_examples=60)
@given(st.tuples(st.integers(-(2**40), 2**40), st.integers(-(2**40), 2**40)), vec(2), floats, vec(3), vec(6), text,
       vec(6))
def test_fixed_reader_gives_the_doubles_the_generated_class_reads(counts, angles, gyro, pressures, legs, arm, mru):
    m = Measurement(0.0, counts, angles, angles[0] * 2, gyro, (gyro, -gyro), pressures, legs, mru)
    payload = codec.plant_measurement(codec.header(gyro, 7, "boot", 123, "plant/measurement"), m, arm)
    read = fixed_reader(PlantMeasurement, joint_angle=2, pendulum_specific_force=2, p_piston=3, platform_leg_length=6,
                        mru=6)
    msg = PlantMeasurement.FromString(payload)
    expected = (*msg.joint_angle, msg.telescope_position, msg.pendulum_gyro_rate, *msg.pendulum_specific_force,
                *msg.p_piston, *msg.platform_leg_length, *msg.mru)
    assert read(payload) == expected


def test_fixed_reader_refuses_other_layouts():
    read = fixed_reader(PlantMeasurement, joint_angle=2, pendulum_specific_force=2, p_piston=3, platform_leg_length=6,
                        mru=6)
    m = Measurement(0.0, (1, 2), (0.1, 0.2), 0.3, 0.4, (0.5, 0.6), (1.0, 2.0, 3.0), (1.0,) * 6, (math.nan,) * 6)
    payload = codec.plant_measurement(codec.header(0.5, 3, "b", 9, "plant/measurement"), m, "ARMED")
    assert read(payload) is not None
    assert read(PlantMeasurement.FromString(payload).SerializeToString()) is None  # upb's own field order
    assert read(b"") is None and read(payload[:20]) is None
    wrong = fixed_reader(PlantMeasurement, joint_angle=3, pendulum_specific_force=2, p_piston=3, platform_leg_length=6,
                         mru=6)
    assert wrong(payload) is None  # another shape: refused, not misread
