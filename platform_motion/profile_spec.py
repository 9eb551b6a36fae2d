"""Typed profile specs (a small TOML table per profile), building them, and checking them.

A spec is one flat table; ``kind`` says which of the other keys apply::

    kind = "jonswap"      # "sine" | "multisine" | "jonswap" | "pm" | "csv" | "mcap"
    hs_m = 2.5            # full scale when scale > 1
    tp_s = 8.0
    scale = 10.0          # Froude 1:N: lengths / N, times / sqrt(N)
    seed = 7
    ramp_s = 5.0          # platform time, s
    duration_s = 600.0    # platform time, s (absent: until cancelled)
    tilt = { frequency_hz = 0.1, pitch_amplitude_rad = 0.035 }   # optional: roll/pitch/surge sines
    vessel = { raos = "osv-80m", heading_deg = 180.0 }            # seas only: a ship's 5-DOF motion

``tilt`` (sine, multisine and the seas) adds deck rotation and surge to the heave: roll, pitch and
surge sines of one frequency, faded in and out with the heave's ``ramp_s`` (``TiltedSine``). Its
frequency and surge amplitude are full scale like the sea's; angles are the same at every scale.

``vessel`` (jonswap and pm) replaces the heave RAO (``rao``) by a ship: the sea's components pass
an RAO table of surge, sway, heave, roll and pitch (``platform_motion.vessel``; ``raos`` names a
shipped table, ``platform_motion/data/<name>.csv``, or a ``.csv`` file relative to the spec's file)
at ``heading_deg`` (the direction the waves travel from the bow towards port: 180 head seas, 150
or 135 bow seas; one of the table's headings), moved to the deck point ``point_m`` (full scale,
from midship at the waterline; default that point), then Froude scaling (lengths / N, angles kept).
It cannot be combined with ``rao`` or ``tilt`` (the table brings its own heave, roll and pitch).

Keys of the sea (``amplitude_m``, ``frequency_hz``, ``components``, ``hs_m``, ``tp_s``,
the RAO's frequencies and periods, a record's times and heave) describe the full-scale
motion when ``scale`` > 1; ``ramp_s``, ``duration_s`` and ``start_s`` are always platform
(model-scale) times, because they describe the session. A key that does not apply to the
kind is an error, never ignored (``hil.scenario.profile_files.load_profile_spec`` loads a table strictly,
naming the file and key). ``kind = "mcap"`` needs a loader from the I/O shell
(``hil.scenario.profile_files.load_mcap_record``): this package reads no MCAP.

``check_motion`` samples any built profile (with its roll/pitch, if it has them) and checks
every DOF and every Stewart leg's stroke through the inverse kinematics (``check_series``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Callable, Literal

import numpy as np

from platform_motion.envelope import (
    Envelope,
    EnvelopeViolation,
    check_series,
    sample_times,
)
from platform_motion.pose import DOF_NAMES
from platform_motion.profiles import (
    HeaveProfile,
    MultiSineHeave,
    ProfileError,
    SineHeave,
    TiltedSine,
    pose_sample_of,
)
from platform_motion.recorded import MotionRecord, RecordedMotion, load_motion_csv
from platform_motion.sea_state import (
    DEFAULT_BAND_RATIO,
    DEFAULT_COMPONENT_COUNT,
    SeaState,
    SecondOrderRao,
    TableRao,
    irregular_heave,
    wave_components,
)
from platform_motion.stewart import StewartGeometry, leg_lengths
from platform_motion.vessel import load_rao_csv, resolve_rao_table, vessel_motion

ProfileKind = Literal["sine", "multisine", "jonswap", "pm", "csv", "mcap"]
McapLoader = Callable[[Path, str, str, bool], MotionRecord]  # (file, topic, field, attitude) -> record


@dataclass(frozen=True)
class SineComponentSpec:
    """One sine of a multi-sine."""

    amplitude_m: float = field(metadata={"min": 0.0, "unit": "m"})
    frequency_hz: float = field(metadata={"min": 1e-4, "unit": "Hz"})
    phase_rad: float = field(default=0.0, metadata={"unit": "rad"})


@dataclass(frozen=True)
class RaoSpec:
    """Vessel heave RAO between the waves and the platform (full-scale frequencies)."""

    kind: Literal["none", "table", "second_order"] = "none"
    frequency_hz: tuple[float, ...] = ()  # table: rows, increasing
    amplitude_ratio: tuple[float, ...] = ()  # table: heave / wave amplitude, m/m
    phase_rad: tuple[float, ...] = ()  # table: heave phase lead over the wave
    natural_period_s: float = field(default=8.0, metadata={"min": 1e-3, "unit": "s"})  # second_order
    damping_ratio: float = field(default=0.3, metadata={"min": 1e-3})  # second_order

    def __post_init__(self) -> None:
        table_given = bool(self.frequency_hz or self.amplitude_ratio or self.phase_rad)
        if self.kind != "table" and table_given:
            raise ValueError(f"rao.frequency_hz, amplitude_ratio and phase_rad apply to rao.kind 'table' only")
        if self.kind != "second_order" and (self.natural_period_s != 8.0 or self.damping_ratio != 0.3):
            raise ValueError("rao.natural_period_s and damping_ratio apply to rao.kind 'second_order' only")

    def build(self) -> TableRao | SecondOrderRao | None:
        if self.kind == "table":
            return TableRao(self.frequency_hz, self.amplitude_ratio, self.phase_rad)
        if self.kind == "second_order":
            return SecondOrderRao(self.natural_period_s, self.damping_ratio)
        return None


@dataclass(frozen=True)
class TiltSpec:
    """Roll, pitch and surge sines added to a heave profile (full-scale frequency and surge; angles at any scale)."""

    frequency_hz: float = field(metadata={"min": 1e-4, "unit": "Hz"})
    roll_amplitude_rad: float = field(default=0.0, metadata={"min": 0.0, "unit": "rad"})
    pitch_amplitude_rad: float = field(default=0.0, metadata={"min": 0.0, "unit": "rad"})
    roll_phase_rad: float = field(default=0.0, metadata={"unit": "rad"})
    pitch_phase_rad: float = field(default=0.0, metadata={"unit": "rad"})
    surge_amplitude_m: float = field(default=0.0, metadata={"min": 0.0, "unit": "m"})  # full scale like the sea's
    surge_phase_rad: float = field(default=0.0, metadata={"unit": "rad"})


@dataclass(frozen=True)
class VesselSpec:
    """A ship between the sea and the platform: its RAO table and the waves' heading."""

    raos: str  # a shipped table's name (platform_motion/data/<name>.csv) or a .csv file relative to the spec
    heading_deg: float = field(default=180.0, metadata={"min": 0.0, "max": 360.0, "unit": "deg"})  # 180: head seas
    # the deck point the platform moves like (the crane's base), full scale, from midship at the waterline:
    # x forward, y to port, z up
    point_m: tuple[float, float, float] = field(default=(0.0, 0.0, 0.0), metadata={"unit": "m"})


_COMMON = frozenset(("kind", "seed", "ramp_s", "duration_s", "scale"))
_HEAVE = _COMMON | {"start_s", "tilt"}  # kinds that synthesise heave (recorded motion brings its own attitude)
KIND_KEYS: dict[str, frozenset[str]] = {
    "sine": _HEAVE | {"amplitude_m", "frequency_hz", "phase_rad"},
    "multisine": _HEAVE | {"components"},
    "jonswap": _HEAVE | {"hs_m", "tp_s", "gamma", "component_count", "band_ratio", "rao", "vessel"},
    "pm": _HEAVE | {"hs_m", "tp_s", "component_count", "band_ratio", "rao", "vessel"},
    "csv": _COMMON | {"file"},
    "mcap": _COMMON | {"file", "topic", "field", "attitude"},
}


@dataclass(frozen=True)
class ProfileSpec:
    """A heave (or ship-motion) profile as data. See the module docstring for scale and units."""

    kind: ProfileKind
    seed: int = 1  # random phases and frequency jitter of sea states
    ramp_s: float = field(default=5.0, metadata={"min": 1e-3, "unit": "s"})  # fade in and out
    duration_s: float | None = field(default=None, metadata={"min": 0.0, "unit": "s"})  # None: until cancelled
    start_s: float = field(default=0.0, metadata={"min": 0.0, "unit": "s"})  # sine, multisine, seas: fade-in start
    scale: float = field(default=1.0, metadata={"min": 1e-6})  # Froude 1:N; 1 = the motion as given
    # sine
    amplitude_m: float = field(default=0.0, metadata={"min": 0.0, "unit": "m"})
    frequency_hz: float = field(default=0.0, metadata={"min": 0.0, "unit": "Hz"})
    phase_rad: float = field(default=0.0, metadata={"unit": "rad"})
    # multisine
    components: tuple[SineComponentSpec, ...] = ()
    # jonswap, pm
    hs_m: float = field(default=0.0, metadata={"min": 0.0, "unit": "m"})
    tp_s: float = field(default=0.0, metadata={"min": 0.0, "unit": "s"})
    gamma: float | None = field(default=None, metadata={"min": 1.0, "max": 10.0})  # None: DNV rule
    component_count: int = field(default=DEFAULT_COMPONENT_COUNT, metadata={"min": 8, "max": 100000})
    band_ratio: tuple[float, float] = DEFAULT_BAND_RATIO  # spectrum band / peak frequency
    rao: RaoSpec = RaoSpec()
    # jonswap, pm: a ship's motion from an RAO table instead of a heave RAO
    vessel: VesselSpec | None = None
    # sine, multisine, jonswap, pm: deck rotation on top of the heave
    tilt: TiltSpec | None = None
    # csv, mcap
    file: str = ""  # relative to the file that holds the spec
    topic: str = ""  # mcap: e.g. "hil/local/platform/state"
    field: str = "heave"  # mcap: the PlatformState field read as heave
    attitude: bool = False  # mcap: also roll and pitch, from orientation_rpy

    def __post_init__(self) -> None:
        allowed = KIND_KEYS[self.kind]
        defaults = ProfileSpec.__dataclass_fields__
        for f in fields(self):
            if f.name not in allowed and getattr(self, f.name) != defaults[f.name].default:
                raise ValueError(f"key {f.name!r} does not apply to kind {self.kind!r} (it takes: {kind_keys(self.kind)})")
        need = {
            "sine": [("frequency_hz", self.frequency_hz > 0.0)],
            "multisine": [("components", len(self.components) > 0)],
            "jonswap": [("hs_m", self.hs_m > 0.0), ("tp_s", self.tp_s > 0.0)],
            "pm": [("hs_m", self.hs_m > 0.0), ("tp_s", self.tp_s > 0.0)],
            "csv": [("file", bool(self.file))],
            "mcap": [("file", bool(self.file)), ("topic", bool(self.topic))],
        }[self.kind]
        for name, ok in need:
            if not ok:
                raise ValueError(f"kind {self.kind!r} needs {name!r} ({_requirement(name)})")
        if self.vessel is not None and self.rao.kind != "none":
            raise ValueError("vessel and rao exclude each other: the vessel's RAO table gives the heave")
        if self.vessel is not None and self.tilt is not None:
            raise ValueError("vessel and tilt exclude each other: the vessel's RAO table gives roll and pitch")
        if self.tilt is not None and self.start_s > 0.0:  # TiltedSine fades in from t = 0, not from start_s
            raise ValueError("tilt needs start_s = 0: the deck's rotation fades in with the profile from its start")


def _vessel_label(vessel: VesselSpec) -> str:
    where = "" if vessel.point_m == (0.0, 0.0, 0.0) else f" at ({', '.join(f'{v:g}' for v in vessel.point_m)}) m"
    return f"{vessel.raos}, heading {vessel.heading_deg:g} deg{where}"


def kind_keys(kind: str) -> str:
    return ", ".join(sorted(KIND_KEYS[kind]))


def _requirement(name: str) -> str:
    return {
        "frequency_hz": "> 0 Hz",
        "components": "a non-empty array of tables {amplitude_m, frequency_hz, phase_rad}",
        "hs_m": "significant wave height > 0 m",
        "tp_s": "peak period > 0 s",
        "file": "a path, relative to the spec's file",
        "topic": "the MCAP topic of a PlatformState stream",
    }[name]


def build_profile(
    spec: ProfileSpec, *, base_dir: str | Path = ".", mcap_loader: McapLoader | None = None
) -> HeaveProfile:
    """The profile a spec describes, at platform scale. Relative files are found from ``base_dir``."""
    heave = _build_motion(spec, base_dir, mcap_loader)
    tilt = spec.tilt
    if tilt is None:
        return heave
    return TiltedSine(heave, tilt.frequency_hz * math.sqrt(spec.scale), tilt.roll_amplitude_rad,
                      tilt.pitch_amplitude_rad, tilt.roll_phase_rad, tilt.pitch_phase_rad,
                      tilt.surge_amplitude_m / spec.scale, tilt.surge_phase_rad, ramp_s=spec.ramp_s)


def _build_motion(spec: ProfileSpec, base_dir: str | Path, mcap_loader: McapLoader | None) -> HeaveProfile:
    n = spec.scale
    root = math.sqrt(n)
    duration_s = math.inf if spec.duration_s is None else spec.duration_s
    if spec.kind == "sine":
        return SineHeave(
            spec.amplitude_m / n, spec.frequency_hz * root, spec.phase_rad,
            ramp_in_s=spec.ramp_s, start_s=spec.start_s, duration_s=duration_s,
        )
    if spec.kind == "multisine":
        return MultiSineHeave(
            tuple(c.amplitude_m / n for c in spec.components),
            tuple(c.frequency_hz * root for c in spec.components),
            tuple(c.phase_rad for c in spec.components),
            ramp_s=spec.ramp_s, start_s=spec.start_s, duration_s=duration_s,
        )
    if spec.kind in ("jonswap", "pm"):
        sea = SeaState(spec.hs_m, spec.tp_s, "pm" if spec.kind == "pm" else "jonswap", spec.gamma)
        if spec.vessel is not None:
            raos = load_rao_csv(resolve_rao_table(spec.vessel.raos, base_dir))
            waves = wave_components(sea, spec.seed, spec.component_count, spec.band_ratio)
            return vessel_motion(waves, raos, spec.vessel.heading_deg, scale=n, ramp_s=spec.ramp_s,
                                 start_s=spec.start_s, duration_s=duration_s, point_m=spec.vessel.point_m,
                                 label=_vessel_label(spec.vessel))
        return irregular_heave(
            sea, seed=spec.seed, ramp_s=spec.ramp_s, duration_s=duration_s, start_s=spec.start_s,
            scale=n, rao=spec.rao.build(), component_count=spec.component_count, band_ratio=spec.band_ratio,
        )
    path = Path(base_dir) / spec.file
    if spec.kind == "csv":
        record = load_motion_csv(path)
    else:
        if mcap_loader is None:
            raise ProfileError("kind 'mcap' needs an MCAP loader (hil.scenario.profile_files.load_mcap_record)")
        record = mcap_loader(path, spec.topic, spec.field, spec.attitude)
    return RecordedMotion(record.froude_scaled(n), ramp_s=spec.ramp_s, duration_s=duration_s)


@dataclass(frozen=True)
class MotionSeries:
    """A profile sampled on a time grid: pose, rates, accelerations (n, 6) in ``DOF_NAMES`` order, legs (n, 6)."""

    t_s: np.ndarray
    pose: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    leg_lengths_m: np.ndarray


def sample_motion(profile: HeaveProfile, geometry: StewartGeometry, t_s: np.ndarray) -> MotionSeries:
    """Pose samples of ``profile`` at ``t_s`` (roll and pitch where it has them) and their leg lengths."""
    samples = [pose_sample_of(profile, float(t)) for t in t_s]
    pose = np.array([s.pose.as_tuple() for s in samples]).reshape(-1, 6)
    return MotionSeries(
        np.asarray(t_s, dtype=float),
        pose,
        np.array([s.velocity.as_tuple() for s in samples]).reshape(-1, 6),
        np.array([s.acceleration.as_tuple() for s in samples]).reshape(-1, 6),
        np.array([leg_lengths(geometry, s.pose) for s in samples]).reshape(-1, 6),
    )


def check_motion(
    envelope: Envelope, geometry: StewartGeometry, profile: HeaveProfile, rate_hz: float, end_s: float | None = None
) -> EnvelopeViolation | None:
    """First sample outside the envelope or a leg's stroke, with roll/pitch where the profile has them.

    Like ``envelope.check_profile`` (which sees heave only), through ``check_series``.
    """
    if end_s is None:
        end_s = profile.duration_s
    if not math.isfinite(end_s):
        raise ValueError("check_motion: the profile runs until cancelled; pass a finite end_s")
    samples = [pose_sample_of(profile, t) for t in sample_times(rate_hz, end_s)]
    times = [k / rate_hz for k in range(len(samples))]
    return check_series(
        envelope, geometry, times,
        [s.pose for s in samples], [s.velocity for s in samples], [s.acceleration for s in samples],
    )


def envelope_margins(envelope: Envelope, geometry: StewartGeometry, series: MotionSeries) -> dict[str, float]:
    """Spare range (limit - peak |value|; negative: beyond it) per DOF and quantity, and of the stroke.

    Keys: ``"<dof>.<position|velocity|acceleration>"`` (SI units of the DOF) and ``"stroke"`` (m,
    the smallest distance of any leg to either end of its stroke).
    """
    out: dict[str, float] = {}
    for index, (dof, limits) in enumerate(zip(DOF_NAMES, envelope.limits())):
        for quantity, values, limit in (
            ("position", series.pose, limits.position),
            ("velocity", series.velocity, limits.velocity),
            ("acceleration", series.acceleration, limits.acceleration),
        ):
            peak = float(np.max(np.abs(values[:, index]))) if len(values) else 0.0
            out[f"{dof}.{quantity}"] = limit - peak
    legs = series.leg_lengths_m
    out["stroke"] = float(min(np.min(legs) - geometry.leg_min_m, geometry.leg_max_m - np.max(legs))) if len(legs) else 0.0
    return out
