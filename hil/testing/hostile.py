"""Hostile inputs on every key a session's services subscribe to, and what must follow from them (no Zenoh here).

tests/test_hostile_inputs.py sends one round through a real-time session, benchmarks/hostile_inputs.py
589 rounds (10 013 messages a key); both judge the outcome with the functions below, from the recording
and what the runner printed. A round is one payload of every kind of KINDS on every key of INPUT_KEYS,
shuffled (`rounds`; a seeded generator draws what a kind leaves open).

The promises: no service crashes; every rejection is counted in its service's health (`refused_by` says
which services must refuse a payload: the same checks, from hil.messages.codec, their callbacks apply) and
said in a bounded number of invalid_input events; no hostile command reaches the valves (HOSTILE_U never
in plant/state), not even a well-formed one of another boot at the current session time (`session_clock`);
the session's own senders lose no sample in the recording.
"""
from __future__ import annotations

import itertools
import math
import random
import re
import time
from collections import Counter, defaultdict
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field

from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

from hil.messages import PlantMeasurement, PlatformState, ValveCommand, codec, make_header
from hil.messages.heave_hil_pb2 import Health, SessionStart, Setpoint, Tick
from hil.messages.throttle import THROTTLE_BURST, THROTTLE_S
from hil.safety.state_machine import SafetyConfig, check_command
from platform_motion.envelope import EM1500_ENVELOPE

HOSTILE_U = 0.7771  # a valve value no controller of this scenario sends: found in plant/state only if applied
INTRUDER_BOOT = "intruder"
RESTARTED_BOOT = "c0ffee0b0075"  # shaped like a service's boot (12 hex digits): another controller process's
# Every boot a hostile payload carries; every other boot in a recording is one of the session's own senders.
HOSTILE_BOOTS = frozenset({INTRUDER_BOOT, RESTARTED_BOOT, "another-session-boot", "x", ""})
CONTROL_PERIOD_S = 0.005  # the shipped scenarios' control period (200 Hz): which measurement is answered now
HUGE_BYTES = 1_000_000
# Every key a service of the session subscribes to (the adapter, the controller, the platform, the recorder).
INPUT_KEYS = ("controller/command", "platform/state", "plant/measurement", "lockstep/tick", "runner/start",
              "plant/health", "events", "viz/crane")
KINDS = ("no schema", "header cut short", "replayed or reordered seq", "NaN", "Inf", "out of range", "wrong shape",
         "names another stream", "another boot", "platform NaN or 1e9", "platform without legs",
         "measurement naming another stream", "tick without header", "health without header", "setpoint",
         "huge", "another boot, now")
SERVICES = ("platform", "controller", "plant", "recorder")
# Who takes each input key in a real-time session (services/*; the runner, which also listens to events, ticks
# and plant/health, keeps no health) and the check it applies before anything else is done with the payload.
SUBSCRIBERS = {
    "controller/command": ("plant", "recorder"),
    "platform/state": ("controller", "plant", "recorder"),
    "plant/measurement": ("controller", "recorder"),
    "lockstep/tick": ("platform", "controller", "plant", "recorder"),
    "runner/start": ("platform", "plant", "recorder"),
    "plant/health": ("recorder",),
    "events": ("recorder",),
    "viz/crane": ("recorder",),
}
_HEADERLESS = frozenset({"viz/crane"})  # a Foxglove schema: the recorder only asks that its bytes parse
# check_command reads nothing of the config but u_tolerance: the limits here are never looked at.
_COMMAND_RULE = SafetyConfig(control_period_s=1.0, q_min=(0.0, 0.0, 0.0), q_max=(0.0, 0.0, 0.0), pressure_max_Pa=0.0)


def command(seq: int, u, stream: str = "controller/command", boot: str = INTRUDER_BOOT) -> bytes:
    """A ValveCommand of session time 1 s answering measurement `seq` (an attacker's idea of one)."""
    return ValveCommand(header=make_header(1.0, seq, boot, time.time_ns(), stream=stream), u=u,
                        measurement_seq=seq).SerializeToString()


def _stale_clock() -> float:
    return 1.0


def session_clock(said: str) -> Callable[[], float]:
    """The session time now, from a real-time `hil run`'s line "session start t0_ns=..." in `said` (its
    output so far); the intruder shares the runner's host, so its clock."""
    m = re.search(r"session start t0_ns=(\d+)", said)
    if m is None:
        raise ValueError("no 'session start t0_ns=' line in the runner's output: not a real-time hil run (yet)")
    t0_ns = int(m.group(1))
    return lambda: (time.time_ns() - t0_ns) / 1e9


def command_of_now(t_s: float, seq: int = 0) -> bytes:
    """Well formed, fresh, answering the measurement of session time `t_s`: only its sender is wrong (another
    controller process than the one the adapter is armed with, `seq` its own count: no gaps, as a sender's)."""
    return ValveCommand(header=make_header(t_s, seq, RESTARTED_BOOT, time.time_ns(), stream="controller/command"),
                        u=[HOSTILE_U] * 3, measurement_seq=max(0, int(t_s / CONTROL_PERIOD_S))).SerializeToString()


def hostile_payloads(rng: random.Random, now_s: Callable[[], float] = _stale_clock) -> list[bytes]:
    """One payload of every hostile kind, in KINDS' order (random where the kind has a value to draw).

    now_s: the session time the "another boot, now" command carries (a session_clock); what a service must
    refuse does not depend on it, so a tally needs no clock."""
    return [
        rng.randbytes(rng.randint(0, 64)),  # bytes of no schema
        b"\x0a\x7f" + bytes(rng.randint(0, 40)),  # a header cut short
        command(rng.randint(0, 5000), [HOSTILE_U] * 3),  # a replayed or reordered seq
        command(1, [math.nan, 0.0, 0.0]),
        command(2, [math.inf, HOSTILE_U, 0.0]),
        command(3, [rng.uniform(1.01, 1e6), 0.0, 0.0]),  # out of range
        command(4, [HOSTILE_U]),  # a wrong shape
        command(5, [HOSTILE_U] * 3, stream="platform/state"),  # names another stream
        command(6, [HOSTILE_U] * 3, boot="another-session-boot"),
        PlatformState(header=make_header(1.0, 9, "x", 1, stream="platform/state"), heave=rng.choice([math.nan, 1e9]),
                      leg_length=[1.7] * 6).SerializeToString(),
        PlatformState(header=make_header(1.0, 9, "x", 1, stream="platform/state")).SerializeToString(),  # no legs
        PlantMeasurement(header=make_header(1.0, 3, "x", 1, stream="controller/command"),
                         joint_angle=[rng.uniform(-9, 9)] * 2).SerializeToString(),
        Tick(tick=10**9, ticks_total=1, phase=rng.choice(["start", "done", "aborted", "x"])).SerializeToString(),
        Health(service="plant").SerializeToString(),
        Setpoint().SerializeToString(),
        bytes(HUGE_BYTES),  # huge
        command_of_now(now_s()),  # another boot, now
    ]


def rounds(rng: random.Random, n: int,
           now_s: Callable[[], float] = _stale_clock) -> Iterator[Iterator[tuple[str, bytes]]]:
    """n rounds of (key, payload): every kind on every key, shuffled within its round. Lazy: a round holds
    8 huge payloads (8 MB), 10 000 a key would hold 5 GB; and each round is an iterator that stamps a command
    "of now" with now_s() as it hands it out (a paced round lasts tens of ms, longer than the deadman's 15)."""
    now = KINDS.index("another boot, now")
    sent: defaultdict[str, itertools.count] = defaultdict(itertools.count)  # per key: each one a sender's own seq
    for _ in range(n):
        flood = [(key, kind, payload) for key in INPUT_KEYS for kind, payload in enumerate(hostile_payloads(rng))]
        rng.shuffle(flood)
        yield ((key, command_of_now(now_s(), next(sent[key])) if kind == now else payload)
               for key, kind, payload in flood)


def _raises(check, *args) -> bool:
    try:
        check(*args)
    except codec.BadInput:
        return True
    return False


# The floods go to sessions of the paper's rig, on the EM1500: a platform/state beyond its limits is refused.
PLATFORM_LIMITS = EM1500_ENVELOPE.limits()


def _refuses(service: str, key: str, payload: bytes) -> bool:
    if service == "recorder":
        if key in _HEADERLESS:
            try:
                SceneUpdate.FromString(payload)
            except Exception:  # protobuf's DecodeError
                return True
            return False
        # check_stream is the recorder's header_of + stream test for every payload made here (the two differ
        # only on a header naming the key's stream followed by bytes that do not parse, which none is).
        return _raises(codec.check_stream, payload, key)
    if key == "controller/command":  # the adapter: undecodable, or decodable and refused by the command rule
        # (a well-formed one of another boot is refused too, but only while ARMED: once the first refusal made the
        # adapter SAFE it is merely not applied, so it is no rejection a tally can count on)
        return bool(check_command(_COMMAND_RULE, codec.command_in(payload)[0]))
    if key == "platform/state":
        return _raises(codec.platform_in, payload, key, PLATFORM_LIMITS)
    if key == "plant/measurement":
        return _raises(codec.measurement_in, payload)
    if key == "lockstep/tick":
        return _raises(codec.message_in, payload, key, Tick)
    if key == "runner/start":
        return _raises(codec.message_in, payload, key, SessionStart)
    raise ValueError(f"{service} takes no {key}")


def refused_by(key: str, payload: bytes) -> tuple[str, ...]:
    """The services that must refuse `payload` on `key` (and count it in their health)."""
    return tuple(s for s in SUBSCRIBERS[key] if _refuses(s, key, payload))


@dataclass
class Tally:
    """What a flood asks of each service: messages on the keys it takes, and how many it must refuse."""

    sent: Counter = field(default_factory=Counter)  # key -> messages
    delivered: Counter = field(default_factory=Counter)  # service -> messages on its keys
    to_refuse: Counter = field(default_factory=Counter)  # service -> of those, the ones it must refuse

    def add(self, key: str, payload: bytes) -> None:
        self.sent[key] += 1
        for service in SUBSCRIBERS[key]:
            self.delivered[service] += 1
        for service in refused_by(key, payload):
            self.to_refuse[service] += 1


def tally(flood: Iterable[tuple[str, bytes]]) -> Tally:
    t = Tally()
    for key, payload in flood:
        t.add(key, payload)
    return t


# -- the outcome, from the recording ---------------------------------------------------------------
def crash_lines(said: str) -> list[str]:
    """Lines of the runner's output (stdout + stderr) that say a service died or raised."""
    return [line for line in said.splitlines() if "exited with" in line or "Traceback" in line]


def refusal_event_bound(session_s: float) -> int:
    """invalid_input events one service may say in a session of `session_s` (hil.messages.throttle: a burst,
    then one per THROTTLE_S of session time)."""
    return THROTTLE_BURST + math.ceil(session_s / THROTTLE_S)


# Where a sender's seq starts: 0, but plant/timing k tells whether measurement k - 1 was answered (from k = 1).
FIRST_SEQ = {"plant/timing": 1}


@dataclass(frozen=True)
class SeqAccount:
    samples: int  # own messages in the file
    lost: int  # own seq numbers missing up to each sender's highest (from the stream's FIRST_SEQ)
    duplicates: int  # own messages in the file twice


@dataclass(frozen=True)
class ArmOutcome:
    final: str  # the adapter's arm state in its last plant/state
    armed_fraction: float  # of the plant/state periods
    safe_reasons: tuple[str, ...]  # the adapter's safe_entered events, in order


@dataclass
class Digest:
    """What the checks need of a recording, read in one pass: every chunk decompressed once (the hostile
    payloads kept verbatim in recorder/rejected make a 10 000-a-key file ~5 GB uncompressed), and
    recorder/rejected only counted, never decoded. Messages of HOSTILE_BOOTS are not the session's own."""

    seqs: dict[str, dict[str, list[int]]] = field(default_factory=dict)  # stream -> own boot -> header.seq
    rejected_inputs: dict[str, int] = field(default_factory=dict)  # service -> in its last health (cumulative)
    events: list = field(default_factory=list)  # the session's own, in file order
    arm: list[str] = field(default_factory=list)  # plant/state arm_state, in file order
    hostile_applied: int = 0  # plant/state periods whose u_applied holds HOSTILE_U (a hostile command applied)
    deadline_missed: list[bool] = field(default_factory=list)  # plant/timing
    kept_apart: int = 0  # messages in recorder/rejected

    def own_seqs(self, stream: str) -> list[int]:
        """header.seq of the session's own messages on `stream`, sorted."""
        return sorted(q for seqs in self.seqs.get(stream, {}).values() for q in seqs)

    def losses(self) -> dict[str, SeqAccount]:
        """Per recorded stream with a header: the own senders' samples, each sender's seq from FIRST_SEQ."""
        out = {}
        for stream, by_boot in self.seqs.items():
            first = FIRST_SEQ.get(stream, 0)
            lost = sum(max(v) + 1 - first - len({q for q in v if q >= first}) for v in by_boot.values())
            out[stream] = SeqAccount(sum(len(v) for v in by_boot.values()), lost,
                                     sum(len(v) - len(set(v)) for v in by_boot.values()))
        return out

    def refusal_events(self) -> Counter:
        """invalid_input events said, per source."""
        return Counter(e.source for e in self.events if e.kind == "invalid_input")

    def arm_outcome(self) -> ArmOutcome:
        safe = tuple(e.detail for e in self.events if e.source == "plant" and e.kind == "safe_entered")
        armed = self.arm.count("ARMED") / len(self.arm) if self.arm else 0.0
        return ArmOutcome(self.arm[-1] if self.arm else "", armed, safe)


def digest(rec, session: str) -> Digest:
    """The Digest of an opened hil.recording.reader.Recording of `session`."""
    from hil.messages import Event, message_class_by_name

    prefix = f"hil/{session}/"
    rejected_topic = f"{prefix}recorder/rejected"
    d = Digest()
    classes = {}
    for channel in rec.channels.values():
        if channel.topic == rejected_topic:
            d.kept_apart += channel.message_count
        elif channel.topic.startswith(prefix):
            cls = message_class_by_name(channel.schema_name)
            if "header" in cls.DESCRIPTOR.fields_by_name:  # the Foxglove schemas (viz/*) carry none of ours
                classes[channel.topic] = cls
    for raw in rec.raw_messages(list(classes)):
        msg = classes[raw.topic].FromString(raw.data)
        stream = raw.topic[len(prefix):]
        if stream == "plant/state" and HOSTILE_U in msg.u_applied:  # whoever sent it: the valves had it
            d.hostile_applied += 1
        boot = msg.header.boot
        if boot in HOSTILE_BOOTS:
            continue
        d.seqs.setdefault(stream, {}).setdefault(boot, []).append(msg.header.seq)
        if isinstance(msg, Event):
            d.events.append(msg)
        elif stream == "plant/state":
            d.arm.append(msg.arm_state)
        elif stream == "plant/timing":
            d.deadline_missed.append(msg.deadline_missed)
        elif stream.endswith("/health") and msg.service in SERVICES:
            d.rejected_inputs[msg.service] = msg.rejected_inputs
    return d
