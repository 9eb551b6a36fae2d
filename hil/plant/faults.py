"""Planned faults of a scenario's [[events]], as pure cores over session time (seeded, deterministic).

* ``SensorFaults``: bias, noise or a stuck value on one sensor reading, applied in the plant's
  sensor path (``hil.plant.sensors.sense``), so `hil sim` and the plant adapter fault alike.
* ``StreamFaults``: added latency and jitter, or a dropout, on a stream the controller and the
  plant exchange. Lockstep needs one message per tick, so a delay of d ticks is played as sample
  k carrying the payload of sample k - d (its data and its header ``t``, under seq k): what a
  receiver gets from a link that delivers late but in order. A dropout sends nothing in real time;
  in lockstep sample k carries the last payload sent before the window (what a receiver holding
  its last input would use). The adapter's deadman on the command's own ``t`` sees both.
"""
from __future__ import annotations

import math
import zlib
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from hil.plant.sensors import SENSOR_UNITS, Measurement, NoiseStream

if TYPE_CHECKING:  # the scenario's events are read, never built, here: the plant does not depend on the schema
    from hil.scenario.schema import EventSpec

_SCALAR_FIELDS = {"telescope": "telescope_m", "gyro": "gyro_radps"}
_INDEXED_FIELDS = {
    "joint1": ("joint_angles_rad", 0), "joint2": ("joint_angles_rad", 1),
    "accel_tangential": ("specific_force_mps2", 0), "accel_radial": ("specific_force_mps2", 1),
    "pressure1": ("piston_pressure_Pa", 0), "pressure2": ("piston_pressure_Pa", 1),
    "pressure3": ("piston_pressure_Pa", 2),
}


def _read(m: Measurement, sensor: str) -> tuple[float, ...]:
    if sensor == "legs":
        return tuple(m.leg_lengths_m)
    if sensor in _SCALAR_FIELDS:
        return (getattr(m, _SCALAR_FIELDS[sensor]),)
    name, i = _INDEXED_FIELDS[sensor]
    return (getattr(m, name)[i],)


def _write(m: Measurement, sensor: str, values: tuple[float, ...], counts_per_rad: float) -> Measurement:
    if sensor == "legs":
        return m._replace(leg_lengths_m=tuple(values))
    if sensor in _SCALAR_FIELDS:
        return m._replace(**{_SCALAR_FIELDS[sensor]: values[0]})
    name, i = _INDEXED_FIELDS[sensor]
    row = list(getattr(m, name))
    if name == "joint_angles_rad":
        # Still a reading an encoder could give: whole counts, and the angle they stand for.
        counts = list(m.encoder_counts)
        counts[i] = int(math.floor(values[0] * counts_per_rad + 0.5))
        row[i] = counts[i] / counts_per_rad
        return m._replace(encoder_counts=tuple(counts), joint_angles_rad=tuple(row))
    row[i] = values[0]
    return m._replace(**{name: tuple(row)})


class SensorFaults:
    """Per-run state of a scenario's sensor faults: each its own seeded noise stream and stuck value."""

    def __init__(self, events: tuple[EventSpec, ...], seed: int, encoder_counts_per_rev: float):
        self.faults = [(i, ev) for i, ev in enumerate(events) if ev.kind == "sensor_fault"]
        self.noise = {i: NoiseStream(seed, f"fault:{i}:{ev.sensor}") for i, ev in self.faults}
        self.stuck: dict[int, tuple[float, ...]] = {}
        self.counts_per_rad = encoder_counts_per_rev / (2.0 * math.pi)
        self._active: frozenset[int] = frozenset()  # faults open at the last transitions() call

    def __bool__(self) -> bool:
        return bool(self.faults)

    def apply(self, m: Measurement) -> Measurement:
        """The measurement with every fault active at m.t_s applied (in event order)."""
        for i, ev in self.faults:
            if not ev.at_s <= m.t_s < ev.end_s:
                continue
            values = _read(m, ev.sensor)
            if ev.mode == "bias":
                values = tuple(v + ev.value for v in values)
            elif ev.mode == "noise":
                values = tuple(v + ev.value * self.noise[i].normal() for v in values)
            else:
                values = self.stuck.setdefault(i, values)
            m = _write(m, ev.sensor, values, self.counts_per_rad)
        return m

    def transitions(self, t_s: float) -> list[str]:
        """One text per fault window that opened or closed since the last call (the "fault" events),
        in event order; call once per sensing, with the measurement's time."""
        active = frozenset(i for i, ev in self.faults if ev.at_s <= t_s < ev.end_s)
        changed = [(i, ev) for i, ev in self.faults if (i in active) != (i in self._active)]
        self._active = active
        return [f"{describe_sensor_fault(ev)}: {'begins' if i in active else 'ends'} at t = {t_s:.4f} s"
                for i, ev in changed]


class FaultEvent(NamedTuple):
    """A fault window opening or closing, as an event (the shape of the adapter's safety events)."""

    kind: str  # always "fault" (hil.messages.EventKind.FAULT), as the stream faults' events
    detail: str


def sensor_fault_events(faults: SensorFaults | None, t_s: float) -> list[FaultEvent]:
    """The "fault" events of a sensing at t_s (none without planned sensor faults)."""
    return [FaultEvent("fault", text) for text in faults.transitions(t_s)] if faults else []


def describe_sensor_fault(ev: EventSpec) -> str:
    unit = SENSOR_UNITS[ev.sensor]
    what = {"bias": f"bias {ev.value:g} {unit}", "noise": f"noise sigma {ev.value:g} {unit}", "stuck": "stuck"}[ev.mode]
    return f"sensor {ev.sensor} {what} over t = [{ev.at_s:g}, {ev.end_s:g}) s"


@dataclass(frozen=True)
class Outgoing:
    """What goes out as sample k: the payload of sample ``source`` (k: untouched), or nothing."""

    source: int
    send: bool = True


class StreamFaults:
    """The planned faults of one stream: which earlier sample goes out as sample k (see module docstring)."""

    def __init__(self, events: tuple[EventSpec, ...], stream: str, dt_s: float, seed: int, lockstep: bool):
        self.faults = [ev for ev in events if ev.kind == "stream_fault" and ev.stream == stream]
        self.dt_s, self.lockstep = dt_s, lockstep
        self._rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, zlib.crc32(stream.encode())])))
        self.last_sent = -1
        self.max_delay_ticks = max((int(math.ceil((ev.latency_s + ev.jitter_s) / dt_s)) + 1 for ev in self.faults),
                                   default=0)

    def __bool__(self) -> bool:
        return bool(self.faults)

    def active(self, t_s: float) -> EventSpec | None:
        for ev in self.faults:
            if ev.at_s <= t_s < ev.end_s:
                return ev
        return None

    def outgoing(self, k: int, t_s: float) -> Outgoing:
        """Call once per sample, in order (k = header.seq, t_s = its header t)."""
        ev = self.active(t_s)
        if ev is None:
            source = k
        elif ev.dropout:
            if not self.lockstep:
                return Outgoing(k, send=False)
            source = self.last_sent if self.last_sent >= 0 else k  # lockstep: the held input, one per tick
        else:
            delay_ticks = int(round((ev.latency_s + ev.jitter_s * float(self._rng.random())) / self.dt_s))
            # In order, like the one link it models: never older than what already went out.
            source = min(k, max(self.last_sent, k - delay_ticks, 0))
        self.last_sent = source
        return Outgoing(source)


def describe_stream_fault(ev: EventSpec) -> str:
    what = "dropout" if ev.dropout else f"latency {ev.latency_s * 1e3:g} ms + jitter up to {ev.jitter_s * 1e3:g} ms"
    return f"stream {ev.stream} {what} over t = [{ev.at_s:g}, {ev.end_s:g}) s"
