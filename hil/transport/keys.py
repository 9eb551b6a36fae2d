"""Every Zenoh key expression of a session, with its message type and rate, in one table.

A key is ``hil/<session>/<service>/<stream>``. Exceptions, kept deliberately few:
``hil/<session>/events`` (one log for the whole session) and the liveliness tokens
``hil/<session>/@live/<service>``: ``@live`` is a Zenoh verbatim chunk, so the recorder's
``hil/<session>/**`` never matches it (tokens are not data), while
``hil/<session>/@live/*`` lists who is alive.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal

ROOT = "hil"
LIVELINESS_CHUNK = "@live"
# Decimated copies for live viewers (verbatim too: the recorder never takes them twice).
VIZ_TAP_CHUNK = "@viz"
# What a person watches: every 10th sample, 20 Hz of a 200 Hz stream. The same decimation makes the 3-D
# scene (viz/*) the services publish and the live taps of the 200 Hz streams; every 4th cost the non-FIFO
# real-time loop's p99 ~0.3 ms more on 2 cores (benchmarks.viewer_overhead; README, "Benchmarks").
VIZ_DECIMATION = 10
# One key-expression chunk: no '/', no wildcards, no '$', '?', '#', and not verbatim ('@').
_CHUNK = re.compile(r"^[A-Za-z0-9_.\-]+$")


class KeyExprError(ValueError):
    """A session, service or stream name that cannot be one chunk of a key expression."""


def check_chunk(what: str, name: str) -> str:
    if not isinstance(name, str) or not _CHUNK.match(name):
        raise KeyExprError(
            f"{what} name {name!r}: expected letters, digits, '_', '-' or '.' "
            "(it becomes one chunk of a Zenoh key expression)"
        )
    return name


def key(session: str, service: str, stream: str) -> str:
    """``hil/<session>/<service>/<stream>``; names are checked to be single plain chunks."""
    return "/".join(
        (ROOT, check_chunk("session", session), check_chunk("service", service), check_chunk("stream", stream))
    )


def session_prefix(session: str) -> str:
    """``hil/<session>``; ``session_prefix(s) + "/**"`` is everything the recorder takes."""
    return f"{ROOT}/{check_chunk('session', session)}"


def events_key(session: str) -> str:
    return f"{session_prefix(session)}/events"


def liveliness_prefix(session: str) -> str:
    return f"{session_prefix(session)}/{LIVELINESS_CHUNK}"


def liveliness_key(session: str, service: str) -> str:
    return f"{liveliness_prefix(session)}/{check_chunk('service', service)}"


def clock_key(session: str, service: str) -> str:
    """The clock-offset queryable every service answers (see `hil.transport.node`)."""
    return key(session, service, "clock")


def viz_tap_key(data_key: str) -> str:
    """``hil/<session>/<service>/<stream>`` -> ``hil/<session>/@viz/<service>/<stream>``."""
    root, session, rest = data_key.split("/", 2)
    return f"{root}/{session}/{VIZ_TAP_CHUNK}/{rest}"


def viz_tap_prefix(session: str) -> str:
    return f"{session_prefix(session)}/{VIZ_TAP_CHUNK}"


def service_of_liveliness_key(token_key: str) -> str:
    """The service name of a liveliness token key (its last chunk)."""
    return token_key.rsplit("/", 1)[-1]


EACH_SERVICE = "<service>"  # placeholder in STREAMS for streams every service has
Kind = Literal["publish", "queryable", "liveliness"]


@dataclass(frozen=True)
class StreamSpec:
    """One row of the stream table: everything the services, the recorder, replay, review and the live
    viewer need to know of a stream."""

    service: str  # a service name, EACH_SERVICE, or "" for session-wide keys
    stream: str
    message_type: str  # protobuf full name, or a plain description for non-protobuf payloads
    rate_hz: float | None  # nominal publish rate; None = on demand / event driven
    control: bool  # QoS (hil.transport.qos): real time sends it DROP + express + REAL_TIME, others DROP; lockstep BLOCK
    kind: Kind = "publish"
    reply_type: str | None = None  # queryables only
    description: str = ""
    viz_every: int = 0  # live viewers get a tap of every n-th sample (@viz/...); 0: no tap
    recorded: bool = True  # a publication the recorder keeps (queryables and tokens are never recorded)

    @property
    def name(self) -> str:
        """``<service>/<stream>`` (``events`` for the session-wide log): the key after ``hil/<session>/``."""
        return f"{self.service}/{self.stream}" if self.service else self.stream

    def key(self, session: str, service: str | None = None) -> str:
        """The concrete key of this row; `service` fills an EACH_SERVICE row."""
        if self.kind == "liveliness":
            return liveliness_key(session, service or self.service)
        if not self.service:
            return f"{session_prefix(session)}/{check_chunk('stream', self.stream)}"
        owner = self.service
        if owner == EACH_SERVICE:
            if service is None:
                raise KeyExprError(f"stream {self.stream!r} exists for every service: pass service=")
            owner = service
        return key(session, owner, self.stream)

    def pattern(self) -> str:
        """The key written with placeholders, as in the docs."""
        if self.kind == "liveliness":
            return f"hil/<session>/{LIVELINESS_CHUNK}/{self.service}"
        middle = f"{self.service}/{self.stream}" if self.service else self.stream
        return f"hil/<session>/{middle}"


SERVICES: tuple[str, ...] = ("platform", "controller", "plant", "recorder")

STREAMS: tuple[StreamSpec, ...] = (
    StreamSpec("platform", "state", "heave_hil.PlatformState", 200.0, True,
               description="pose, velocity, acceleration, leg lengths; heave, heave_rate, heave_accel", viz_every=VIZ_DECIMATION),
    StreamSpec("target", "state", "heave_hil.PlatformState", 200.0, True,
               description="ship to ship only ([target]): the second platform's pose, velocity, acceleration, "
                           "from its own generator (services.target_generator); the controller follows a point of it"),
    StreamSpec("platform", "actual", "heave_hil.PlatformState", 200.0, False,
               description="with --platform-rig only: the pose the Stewart platform's controller reports over MAVLink "
                           "(no acceleration: NaN)"),
    StreamSpec("platform", "inject", "heave_hil.InjectRequest", None, False, kind="queryable",
               reply_type="heave_hil.InjectReply",
               description="`hil inject`: a heave profile (or a stop) from session time T, checked against the "
                           "envelope from T on, cross-faded in at T's tick; the reply says accepted (start_t) or why not"),
    StreamSpec("controller", "command", "heave_hil.ValveCommand", 200.0, True,
               description="valve spools u[3] in [-1, 1] and the measurement_seq they answer", viz_every=VIZ_DECIMATION),
    StreamSpec("controller", "status", "heave_hil.ControllerStatus", 200.0, False,
               description="x_ref, xd_ref, qd_ref, lqr_accel, lqr_velocity, q4_estimate", viz_every=VIZ_DECIMATION),
    StreamSpec("controller", "setpoint", "heave_hil.Setpoint", None, False, kind="queryable",
               reply_type="heave_hil.SetpointReply",
               description="operator tool-point target (global frame), checked against the workspace; "
                           "starts a minimum-jerk move from the current reference"),
    StreamSpec("plant", "measurement", "heave_hil.PlantMeasurement", 200.0, True,
               description="raw sensor readings (plant steps at 2 kHz internally), and the deck's MRU (`mru`, NaN without one, `docs/mru.md`)", viz_every=VIZ_DECIMATION),
    StreamSpec("plant", "timing", "heave_hil.LoopTiming", 200.0, False,
               description="real-time only: per period, the answer to the last measurement (latency, deadline miss)"),
    StreamSpec("plant", "arm", "heave_hil.ArmRequest", None, False, kind="queryable",
               reply_type="heave_hil.ArmReply", description="operator arm / disarm / e-stop"),
    StreamSpec("runner", "start", "heave_hil.SessionStart", None, False,
               description="real-time only: session time 0 (Unix ns) for every service, once all are ready"),
    StreamSpec("plant", "state", "heave_hil.PlantState", 200.0, False,
               description="ground truth (the simulated plant, or RIG_TRUTH from the rig emulator; never from a real "
                           "rig): q, qd, tool_local, tool_global, u_applied", viz_every=VIZ_DECIMATION),
    StreamSpec("recorder", "status", "heave_hil.RecorderStatus", 2.0, False,
               description="the file, messages received and written, bytes (payload, on disk), dropped, lost, held; receive rate"),
    StreamSpec(EACH_SERVICE, "health", "heave_hil.Health", 2.0, False,
               description="loop timing, overruns, rejected inputs, drops"),
    StreamSpec("", "events", "heave_hil.Event", None, False,
               description="session-wide log of events (arm state changes, faults, alarms)"),
    StreamSpec(EACH_SERVICE, "clock", "empty query", None, False,
               kind="queryable", reply_type="heave_hil.ClockReply",
               description="clock-offset ping-pong (NTP style: the replier's receive and transmit times, its boot "
                           "and host); query with an empty payload"),
    StreamSpec("recorder", "clock_sync", "heave_hil.ClockDiagnostic", 5.0, False,
               description="one per live service each second (5 Hz for four services and the runner): the clock offset the recorder applies (min-RTT sample "
                           "of a window), its RTT and uncertainty (RTT/2), the alarm state"),
    StreamSpec("recorder", "progress", "empty query", None, False, kind="queryable", reply_type="JSON",
               description="{topic: [messages, last seq]} of what the recorder holds, so a runner knows when the "
                           "last tick is in"),
    StreamSpec("recorder", "loss", "heave_hil.RecordingLoss", None, False,
               description="samples the recorder could not recover after a link cut: stream, sender run, seq "
                           "interval, count and the session times around it"),
    StreamSpec("recorder", "rejected", "heave_hil.RejectedInput", None, False,
               description="what arrived on a recorded key without being that stream's (its header names another "
                           "stream, or its bytes do not parse): kept apart, verbatim, with why; written by the "
                           "recorder itself"),
    StreamSpec("lockstep", "tick", "heave_hil.Tick", None, True,
               description="lockstep mode only: the session clock steps every participant"),
    StreamSpec("viz", "platform", "foxglove.FrameTransform", 20.0, False,
               description="the platform's pose for viewers (Foxglove's well-known schema, no header of ours), "
                           f"every {VIZ_DECIMATION}th period"),
    StreamSpec("viz", "crane", "foxglove.SceneUpdate", 20.0, False,
               description=f"the crane and its payload drawn in 3-D for viewers, every {VIZ_DECIMATION}th period"),
    StreamSpec("viz", "crane_tf", "foxglove.FrameTransforms", 20.0, False,
               description="the crane's URDF link frames (hil.review.urdf) of every decimated plant/state, at its "
                           "period's deck pitch: derived off the loop by the recorder (and `hil sim`, the live "
                           "Foxglove bridge), never published by a service"),
    StreamSpec("@viz/<service>", "<stream>", "as the tapped stream", 20.0, False, recorded=False,
               description=f"every {VIZ_DECIMATION}th sample of the streams with a tap (platform/state, plant/measurement, "
                           "plant/state, controller/command, controller/status), published only while a live viewer "
                           "subscribes"),
    StreamSpec(EACH_SERVICE, "", "liveliness token (no payload)", None, False, kind="liveliness",
               description="present while the service's Zenoh session is alive"),
)


VIZ_TAPPED = tuple(spec.name for spec in STREAMS if spec.viz_every)


def by_name(name: str) -> StreamSpec:
    """The STREAMS row of ``<service>/<stream>`` (or ``events``); per-service rows match any service."""
    service, _, stream_name = name.rpartition("/")
    return stream(service, stream_name)


def topic(session: str, name: str) -> str:
    """``hil/<session>/<name>`` for a stream of the table (``plant/state``, ``events``, ``recorder/health``, ...):
    its key on Zenoh, and its topic in the recording."""
    spec = by_name(name)
    if not spec.service:
        return spec.key(session)
    service, _, stream_name = name.rpartition("/")
    return key(session, service, stream_name)


def message_class(spec: StreamSpec):
    """The protobuf class of a stream's messages (hil.messages resolves heave_hil.* and foxglove.*)."""
    from hil.messages import message_class_by_name

    return message_class_by_name(spec.message_type)


def _recorded(spec: StreamSpec) -> bool:
    """A publication the recorder keeps (not a tap: those are copies for viewers)."""
    return spec.kind == "publish" and spec.recorded and not spec.service.startswith("@")


def recorded_types(session: str) -> dict[str, type]:
    """Every recorded publication's key -> its message class, for the rows of one owner (a per-service row,
    health, is matched when a service's sample arrives: `recorded_type_of_key`)."""
    return {spec.key(session): message_class(spec) for spec in STREAMS if _recorded(spec) and spec.service != EACH_SERVICE}


def recorded_type_of_key(session: str, data_key: str):
    """The message class of a recorded key of this session (a per-service row matches any service), or None."""
    spec = spec_of_key(data_key) if data_key.startswith(f"{session_prefix(session)}/") else None
    return message_class(spec) if spec is not None and _recorded(spec) else None


def spec_of_key(data_key: str) -> StreamSpec | None:
    """The STREAMS row a concrete ``hil/<session>/...`` key belongs to (None: not a stream of the table)."""
    parts = data_key.split("/", 2)
    if len(parts) != 3 or parts[0] != ROOT:
        return None
    try:
        return by_name(parts[2])
    except KeyExprError:
        return None


def stream(service: str, stream_name: str) -> StreamSpec:
    """The STREAMS row for `service`/`stream_name` (per-service rows match any service)."""
    for spec in STREAMS:
        if spec.stream == stream_name and spec.service in (service, EACH_SERVICE):
            return spec
    raise KeyExprError(f"no stream {service}/{stream_name} in hil.transport.keys.STREAMS")


def _code(type_name: str) -> str:
    return type_name if " " in type_name else f"`{type_name}`"


def streams_markdown() -> str:
    """The stream table as Markdown, for the project's docs."""
    lines = [
        "| key expression | kind | message type | rate | control path | viz tap | recorded | what |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for spec in STREAMS:
        message = _code(spec.message_type)
        if spec.reply_type:
            message += f" → {_code(spec.reply_type)}"
        rate = "on demand" if spec.rate_hz is None else f"{spec.rate_hz:g} Hz"
        tap = f"1 in {spec.viz_every}" if spec.viz_every else "-"
        recorded = "yes" if spec.kind == "publish" and spec.recorded else "no"
        lines.append(
            f"| `{spec.pattern()}` | {spec.kind} | {message} | {rate} | "
            f"{'yes' if spec.control else 'no'} | {tap} | {recorded} | {spec.description} |"
        )
    return "\n".join(lines) + "\n"
