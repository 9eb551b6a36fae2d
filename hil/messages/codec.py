"""Named values <-> protobuf bytes: the one place the message contract is filled in.

The same functions serve `hil sim` and the services, so a recording is the same whichever
produced it.
"""
from __future__ import annotations

import functools
import math

from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

from hil.messages import (
    ControllerStatus,
    Event,
    Header,
    PlantMeasurement,
    PlantState,
    PlatformState,
    ValveCommand,
)
from hil.messages.fastpb import encoder, fixed_reader, varint
from hil.messages.heave_hil_pb2 import HeaderOnly
from hil.plant import model as plant_model
from hil.plant.mru import NAN_READING
from hil.plant.sensors import Measurement
from hil.safety import state_machine as safety

# The hot encoders (five messages per control period): fixed shapes, see hil/messages/fastpb.py.
_header = encoder(Header)
_platform_state = encoder(PlatformState, position=3, orientation_rpy=3, velocity=6, acceleration=6, leg_length=6)
_plant_measurement = encoder(PlantMeasurement, joint_angle=2, pendulum_specific_force=2, p_piston=3,
                             platform_leg_length=6, mru=6)
_plant_state = encoder(PlantState, q=4, qd=4, tool_local=2, tool_global=2, u_applied=3, spool=3, p_piston=3,
                       cylinder_position=3, payload_global=2)
_valve_command = encoder(ValveCommand, u=3)
_controller_status = encoder(ControllerStatus, x_ref=2, xd_ref=2, qd_ref=3, tool_measured=2)


def header(t_s: float, seq: int, boot: str, publish_time_ns: int, stream: str) -> bytes:
    """The encoded Header every message of ours carries; `stream`: "<service>/<stream>" it goes out on."""
    return _header(t_s, seq, boot, publish_time_ns, stream)


def header_prefix(t_s: float, seq: int, boot: str, publish_time_ns: int) -> bytes:
    """A Header without its stream; `prefix + stream_field(name)` == header(..., name), byte for byte (the
    stream is its last field): one encode for the several streams of a simulated period."""
    return _header(t_s, seq, boot, publish_time_ns, "")[:-len(_EMPTY_STREAM)]


@functools.lru_cache(maxsize=256)
def stream_field(stream: str) -> bytes:
    """Header's stream field, encoded (cached: a session has a few dozen streams)."""
    return _STREAM_TAG + varint(len(stream.encode())) + stream.encode()


_STREAM_TAG = bytes([5 << 3 | 2])  # Header.stream: field 5, length-delimited
_EMPTY_STREAM = _STREAM_TAG + b"\x00"


class BadInput(ValueError):
    """A control-path input refused: the message says what was wrong with it."""


class WrongStream(BadInput):
    """A payload whose header names another stream than the one it arrived on (or none)."""


def check_stream(payload: bytes, expected: str) -> Header:
    """The payload's header, when it names `expected`; WrongStream otherwise (or on bytes that do not
    parse). Checked before anything else of a control-path input is decoded or applied."""
    try:
        hdr = HeaderOnly.FromString(payload).header
    except Exception as exc:  # protobuf's DecodeError, and its RuntimeWarning-free variants
        raise WrongStream(f"not one of our messages (no header parses: {exc})") from None
    if hdr.stream != expected:
        named = f"names stream {hdr.stream!r}" if hdr.stream else "names no stream"
        raise WrongStream(f"its header {named}, not {expected!r}")
    return hdr


def platform_state(hdr: bytes, st, profile_name: str, ramping: bool) -> bytes:
    pose = st.pose
    return _platform_state(
        hdr, st.heave_m, st.heave_rate_mps, st.heave_accel_mps2, (pose.x_m, pose.y_m, pose.z_m),
        (pose.roll_rad, pose.pitch_rad, pose.yaw_rad), st.velocity.as_tuple(), st.acceleration.as_tuple(),
        st.leg_lengths_m, profile_name, ramping,
    )


def plant_measurement(hdr: bytes, m, arm_state: str) -> bytes:
    return _plant_measurement(
        hdr, m.encoder_counts, m.joint_angles_rad, m.telescope_m, m.gyro_radps, m.specific_force_mps2,
        m.piston_pressure_Pa, m.leg_lengths_m, arm_state, m.mru,
    )


def plant_state(hdr: bytes, tr, u_applied, heave: tuple[float, float, float], arm_state: str, lhv_open: bool) -> bytes:
    return _plant_state(
        hdr, tr.q, tr.qd, tr.tool_local, tr.tool_global, u_applied, tr.spool, tr.p_piston, tr.cylinder_position,
        heave[0], heave[1], heave[2], arm_state, lhv_open, tr.payload_global,
    )


def valve_command(hdr: bytes, out) -> bytes:
    return _valve_command(hdr, out.u, out.measurement_seq)


def controller_status(hdr: bytes, out, swing_damping: str) -> bytes:
    return _controller_status(
        hdr, out.x_ref, out.xd_ref, out.qd_ref, out.lqr_accel, out.lqr_velocity, out.lqr_offset, out.q4_estimate,
        out.q4_rate_estimate, out.tool_measured, out.valve_scale, swing_damping,
    )


def event(hdr: bytes, source: str, kind: str, detail: str) -> bytes:
    msg = Event(source=source, kind=kind, detail=detail)
    msg.header.ParseFromString(hdr)
    return msg.SerializeToString()


def decode_valve_command(payload: bytes) -> ValveCommand:
    msg = ValveCommand()
    msg.ParseFromString(payload)
    return msg


def _stamp(msg, t_ns: int) -> None:
    msg.timestamp.seconds = t_ns // 1_000_000_000
    msg.timestamp.nanos = t_ns % 1_000_000_000


def platform_transform(t_ns: int, pose) -> bytes:
    """foxglove.FrameTransform world -> platform (rerun shows it as a Transform3D)."""
    msg = FrameTransform(parent_frame_id="world", child_frame_id="platform")
    _stamp(msg, t_ns)
    msg.translation.x, msg.translation.y, msg.translation.z = pose.x_m, pose.y_m, pose.z_m
    cr, sr = math.cos(pose.roll_rad / 2), math.sin(pose.roll_rad / 2)
    cp, sp = math.cos(pose.pitch_rad / 2), math.sin(pose.pitch_rad / 2)
    cy, sy = math.cos(pose.yaw_rad / 2), math.sin(pose.yaw_rad / 2)
    msg.rotation.w = cr * cp * cy + sr * sp * sy
    msg.rotation.x = sr * cp * cy - cr * sp * sy
    msg.rotation.y = cr * sp * cy + sr * cp * sy
    msg.rotation.z = cr * cp * sy - sr * sp * cy
    return msg.SerializeToString()


def crane_geometry(rig) -> tuple[float, float, float, tuple[float, float]]:
    """What `crane_scene` draws a `hil.plant.params.Rig` with: L1, L2, Lc and joint 1's offset r0 on the deck."""
    g = rig.geometry
    return g.link1_length_m, g.link2_length_m, rig.payload.com_distance_m, tuple(g.base_offset_m)


def crane_points(q: tuple[float, ...], l1_m: float, l2_m: float, lc_m: float, r0_m: tuple[float, float] = (0.0, 0.0),
                 deck_angle_rad: float = 0.0) -> tuple[tuple[float, float], ...]:
    """Joint 1, joint 2, the tool point and the payload centre in the platform frame's x-z plane (x1 -> x, x2 -> z):
    joint 1 at r0 from the platform's centre (docs/conventions.md); q4 is from the gravity vertical, so the rope
    hangs turned by -phi on the deck (phi = -pitch)."""
    q1, q2, q3, q4 = q
    j1 = (r0_m[0], r0_m[1])
    j2 = (j1[0] + l1_m * math.cos(q1), j1[1] + l1_m * math.sin(q1))
    reach = l2_m + q3
    tool = (j2[0] + reach * math.cos(q1 - q2), j2[1] + reach * math.sin(q1 - q2))
    rope = q4 - deck_angle_rad
    payload = (tool[0] + lc_m * math.sin(rope), tool[1] - lc_m * math.cos(rope))
    return j1, j2, tool, payload


def crane_scene(t_ns: int, q: tuple[float, ...], l1_m: float, l2_m: float, lc_m: float,
                r0_m: tuple[float, float] = (0.0, 0.0), deck_angle_rad: float = 0.0) -> bytes:
    """foxglove.SceneUpdate: links and payload as line strips in the platform frame (x1 -> x, x2 -> z), the
    points of `crane_points` (the URDF's joints, hil.review.urdf)."""
    points = crane_points(q, l1_m, l2_m, lc_m, r0_m, deck_angle_rad)
    payload = points[-1]
    scene = SceneUpdate()
    entity = scene.entities.add()
    _stamp(entity, t_ns)
    entity.frame_id = "platform"
    entity.id = "crane"
    entity.frame_locked = True
    strip = entity.lines.add()
    strip.type = 0  # LINE_STRIP
    strip.thickness = 0.04
    strip.scale_invariant = False
    strip.pose.orientation.w = 1.0
    strip.color.r, strip.color.g, strip.color.b, strip.color.a = 0.95, 0.6, 0.1, 1.0
    for x, z in points:
        pt = strip.points.add()
        pt.x, pt.z = x, z
    sphere = entity.spheres.add()
    sphere.pose.position.x, sphere.pose.position.z = payload
    sphere.pose.orientation.w = 1.0
    sphere.size.x = sphere.size.y = sphere.size.z = 0.12
    sphere.color.r, sphere.color.g, sphere.color.b, sphere.color.a = 0.2, 0.5, 0.9, 1.0
    return scene.SerializeToString()


# -- wire -> the cores' values (what the plant adapter's backends take in) --------------------
# What the plant and the controller need of a platform/state: (field, lengths it may have; 0 = absent).
_PLATFORM_SHAPES = (("position", (0, 3)), ("orientation_rpy", (0, 3)), ("velocity", (0, 6)), ("acceleration", (0, 6)),
                    ("leg_length", (6,)))


# Beyond its platform's envelope by half again: no motion it was checked for, a sender's fault (every motion a
# generator publishes was checked against the envelope before it moved; the margin keeps a check's edge clear).
BEYOND_ENVELOPE_FACTOR = 1.5
_DOFS = ("surge", "sway", "heave", "roll", "pitch", "yaw")
_DOF_UNITS = ("m", "m", "m", "rad", "rad", "rad")


def platform_in(payload: bytes, stream: str = "platform/state", limits=None) -> PlatformState:
    """A platform state as an input takes it: its header names `stream`, its vectors have their shapes, every
    number is finite and, with `limits` (the platform's six DofLimits, platform_motion.Envelope.limits()), none is
    beyond BEYOND_ENVELOPE_FACTOR x its limit; BadInput naming what is wrong otherwise (a fault, a hostile or
    foreign sender)."""
    check_stream(payload, stream)
    try:
        msg = PlatformState.FromString(payload)
    except Exception as exc:  # protobuf's DecodeError
        raise BadInput(f"not a heave_hil.PlatformState: {exc}") from None
    for name, lengths in _PLATFORM_SHAPES:
        n = len(getattr(msg, name))
        if n not in lengths:
            raise BadInput(f"{name} has {n} elements, expected {' or '.join(map(str, lengths))}")
    for name in ("heave", "heave_rate", "heave_accel"):
        if not math.isfinite(getattr(msg, name)):
            raise BadInput(f"{name} = {getattr(msg, name)} is not finite")
    if not math.isfinite(msg.header.t):
        raise BadInput(f"header.t = {msg.header.t} is not finite")
    for name, _ in _PLATFORM_SHAPES:
        bad = [v for v in getattr(msg, name) if not math.isfinite(v)]
        if bad:
            raise BadInput(f"{name} holds {bad[0]}, not finite")
    if limits is not None:
        why = _beyond(msg, limits)
        if why:
            raise BadInput(why)
    return msg


def _beyond(msg: PlatformState, limits) -> str:
    """The first value of `msg` beyond BEYOND_ENVELOPE_FACTOR x its DOF's limit ("" if none)."""
    f = BEYOND_ENVELOPE_FACTOR
    quantities = (("position", (*msg.position, *msg.orientation_rpy), ""), ("velocity", msg.velocity, "/s"),
                  ("acceleration", msg.acceleration, "/s^2"))
    for quantity, values, per in quantities:
        for dof, unit, lim, value in zip(_DOFS, _DOF_UNITS, limits, values):
            limit = getattr(lim, quantity)
            if abs(value) > f * limit:
                return (f"{dof} {quantity} {value:.6g} {unit}{per} is beyond {f:g} x the platform's limit "
                        f"{limit:.6g} {unit}{per}: not a motion it can make")
    for name, quantity, per in (("heave", "position", ""), ("heave_rate", "velocity", "/s"),
                                ("heave_accel", "acceleration", "/s^2")):
        limit = getattr(limits[2], quantity)
        if abs(getattr(msg, name)) > f * limit:
            return (f"{name} {getattr(msg, name):.6g} m{per} is beyond {f:g} x the platform's limit {limit:.6g} m{per}: "
                    "not a motion it can make")
    return ""


def message_in(payload: bytes, stream: str, cls):
    """A session-control message (a Tick, a SessionStart) as an input takes it: its header names `stream`
    and it parses as `cls`; BadInput otherwise."""
    check_stream(payload, stream)
    try:
        return cls.FromString(payload)
    except Exception as exc:  # protobuf's DecodeError
        raise BadInput(f"not a {cls.DESCRIPTOR.full_name}: {exc}") from None


def measurement_in(payload: bytes) -> PlantMeasurement:
    """A plant measurement as the controller takes it: its header names plant/measurement; BadInput else
    (its values are the estimator's to judge, as a real sensor's would be)."""
    check_stream(payload, "plant/measurement")
    try:
        return PlantMeasurement.FromString(payload)
    except Exception as exc:  # protobuf's DecodeError
        raise BadInput(f"not a heave_hil.PlantMeasurement: {exc}") from None


def deck_of(msg: PlatformState) -> plant_model.DeckMotion:
    """The deck's rotation and surge the plant feels from a platform/state message (level if it carries no pose)."""
    if len(msg.orientation_rpy) < 3 or len(msg.position) < 3 or len(msg.velocity) < 6 or len(msg.acceleration) < 6:
        return plant_model.LEVEL
    return plant_model.deck_motion(msg.orientation_rpy[0], msg.orientation_rpy[1], msg.velocity[4], msg.acceleration[4],
                                   msg.position[0], msg.acceleration[0])


COMMAND_STREAM = "controller/command"


def command_in(payload: bytes) -> tuple[safety.CommandIn, int]:
    """The command as the state machine sees it, and its measurement_seq (-1 if undecodable or not a
    controller/command: a payload of another stream is refused whatever its shape)."""
    try:
        check_stream(payload, COMMAND_STREAM)
    except WrongStream as exc:
        return safety.CommandIn(float("nan"), (), -1, f"not a {COMMAND_STREAM}: {exc}"), -1
    try:
        msg = ValveCommand.FromString(payload)
    except Exception as exc:  # a payload of another schema: refused and counted, never applied
        return safety.CommandIn(float("nan"), (), -1, f"not a heave_hil.ValveCommand: {exc}"), -1
    if not msg.HasField("header"):
        return safety.CommandIn(float("nan"), tuple(msg.u), -1, "no header"), -1
    return safety.CommandIn(msg.header.t, tuple(msg.u), msg.header.seq, boot=msg.header.boot), msg.measurement_seq


def measurement_of(msg: PlantMeasurement) -> Measurement:
    """The named measurement a PlantMeasurement carries (its MRU NaN if it has none: schema 5 and before)."""
    return Measurement(
        t_s=msg.header.t, encoder_counts=tuple(msg.encoder_counts), joint_angles_rad=tuple(msg.joint_angle),
        telescope_m=msg.telescope_position, gyro_radps=msg.pendulum_gyro_rate,
        specific_force_mps2=tuple(msg.pendulum_specific_force), piston_pressure_Pa=tuple(msg.p_piston),
        leg_lengths_m=tuple(msg.platform_leg_length), mru=tuple(msg.mru) if len(msg.mru) == 6 else NAN_READING,
    )


# The doubles of a measurement as hil.messages.codec lays them out (joint_angle 2, telescope, gyro, specific force 2,
# p_piston 3, leg lengths 6, MRU 6): one struct read instead of six repeated-field copies (~2 against ~4 us).
_measurement_doubles = fixed_reader(PlantMeasurement, joint_angle=2, pendulum_specific_force=2, p_piston=3,
                                    platform_leg_length=6, mru=6)


def measurement_from(msg: PlantMeasurement, payload: bytes) -> Measurement:
    """measurement_of(msg), read from the payload's fixed block when it has hil.messages.codec's layout."""
    d = _measurement_doubles(payload)
    if d is None:  # another writer's layout (a fault's re-stamped payload, a foreign tool): the generic path
        return measurement_of(msg)
    return Measurement(msg.header.t, tuple(msg.encoder_counts), d[0:2], d[2], d[3], d[4:6], d[6:9], d[9:15], d[15:21])
