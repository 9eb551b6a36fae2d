"""Recorded motion (heave, optionally roll and pitch) played back as a smooth profile.

A record is a time series ``t_s`` (strictly increasing) with ``z_m`` and, optionally,
``roll_rad`` and ``pitch_rad``. ``RecordedMotion`` interpolates each channel with a cubic
spline (C2: rate and acceleration exist and are continuous; 'not-a-knot' ends), maps
profile time 0 onto the record's first sample, and multiplies by the same septic fade
window as the analytic profiles, so playback starts and ends at rest at neutral whatever
the record does at its ends. Froude scaling 1:N: lengths / N, times / sqrt(N), angles kept.

CSV format (``parse_motion_csv``): a header row, then numbers; columns ``t`` (s), ``z``
(m) and optionally ``roll``, ``pitch`` (rad), or ``roll_deg``, ``pitch_deg``. Aliases:
``t_s``, ``z_m``/``heave``/``heave_m``, ``roll_rad``, ``pitch_rad``. Extra columns are ignored.
Lines starting with ``#`` are comments. MCAP recordings are read in ``hil.scenario.profile_files``
(the I/O shell) and handed over as a ``MotionRecord``.
"""

from __future__ import annotations

import csv
import io
import math
import os
from dataclasses import KW_ONLY, dataclass

import numpy as np

from platform_motion.pose import Pose, PoseAcceleration, PoseVelocity
from platform_motion.profiles import (
    HeaveSample,
    PoseSample,
    ProfileError,
    fade_window,
    windowed,
)
from platform_motion.sea_state import check_scale

_ALIASES = {
    "t": "t",
    "t_s": "t",
    "z": "z",
    "z_m": "z",
    "heave": "z",
    "heave_m": "z",
    "roll": "roll",
    "roll_rad": "roll",
    "pitch": "pitch",
    "pitch_rad": "pitch",
    "roll_deg": "roll_deg",
    "pitch_deg": "pitch_deg",
}


class RecordedMotionError(ProfileError):
    """A record that cannot be played: names the source, and the line or column at fault."""


@dataclass(frozen=True)
class MotionRecord:
    """A recorded motion: time (s), heave (m) and optional roll, pitch (rad), at full or model scale."""

    t_s: tuple[float, ...]
    z_m: tuple[float, ...]
    roll_rad: tuple[float, ...] | None = None
    pitch_rad: tuple[float, ...] | None = None
    source: str = "<record>"

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, dtype=float)
        if len(t) < 4:
            raise RecordedMotionError(f"{self.source}: a record needs at least 4 samples, got {len(t)}")
        channels = {"t": self.t_s, "z": self.z_m, "roll": self.roll_rad, "pitch": self.pitch_rad}
        for name, values in channels.items():
            if values is None:
                continue
            array = np.asarray(values, dtype=float)
            if len(array) != len(t):
                raise RecordedMotionError(f"{self.source}: column {name!r} has {len(array)} values, t has {len(t)}")
            bad = np.flatnonzero(~np.isfinite(array))
            if len(bad):
                raise RecordedMotionError(
                    f"{self.source}: column {name!r} is not a finite number at sample {int(bad[0])} "
                    f"(t = {self.t_s[bad[0]]!r})"
                )
        steps = np.diff(t)
        bad = np.flatnonzero(steps <= 0.0)
        if len(bad):
            k = int(bad[0]) + 1
            raise RecordedMotionError(
                f"{self.source}: time must increase strictly; sample {k} has t = {t[k]!r} s after t = {t[k - 1]!r} s"
            )

    @property
    def has_attitude(self) -> bool:
        return self.roll_rad is not None or self.pitch_rad is not None

    @property
    def span_s(self) -> float:
        return self.t_s[-1] - self.t_s[0]

    def froude_scaled(self, scale: float) -> MotionRecord:
        """The record at model scale 1:scale (times / sqrt(N), heave / N, angles unchanged)."""
        check_scale(scale)
        root = math.sqrt(scale)
        return MotionRecord(
            tuple(v / root for v in self.t_s),
            tuple(v / scale for v in self.z_m),
            self.roll_rad,
            self.pitch_rad,
            self.source,
        )


def parse_motion_csv(text: str, source: str = "<csv>") -> MotionRecord:
    """A ``MotionRecord`` from CSV text (format in the module docstring)."""
    rows = [row for row in csv.reader(io.StringIO(text)) if row and not row[0].lstrip().startswith("#")]
    if not rows:
        raise RecordedMotionError(f"{source}: empty file; expected a header row with columns t, z[, roll, pitch]")
    header = [name.strip().lower() for name in rows[0]]
    columns: dict[str, int] = {}
    for index, name in enumerate(header):
        canonical = _ALIASES.get(name)
        if canonical is None:
            continue
        if canonical in columns or (canonical.endswith("_deg") and canonical[:-4] in columns) or (
            canonical + "_deg" in columns
        ):
            raise RecordedMotionError(f"{source}: line 1: column {name!r} given twice (or in rad and in deg)")
        columns[canonical] = index
    for required in ("t", "z"):
        if required not in columns:
            raise RecordedMotionError(
                f"{source}: line 1: missing column {required!r}; expected columns t, z[, roll, pitch] "
                f"(got {', '.join(header) or 'none'})"
            )
    values: dict[str, list[float]] = {name: [] for name in columns}
    for line_no, row in enumerate(rows[1:], start=2):
        for name, index in columns.items():
            if index >= len(row):
                raise RecordedMotionError(f"{source}: line {line_no}: no value in column {header[index]!r}")
            cell = row[index].strip()
            try:
                number = float(cell)
            except ValueError:
                raise RecordedMotionError(
                    f"{source}: line {line_no}: column {header[index]!r} is {cell!r}, not a number"
                ) from None
            if not math.isfinite(number):
                raise RecordedMotionError(
                    f"{source}: line {line_no}: column {header[index]!r} is {cell!r}, not a finite number"
                )
            values[name].append(number)
    for name in ("roll", "pitch"):
        if f"{name}_deg" in values:
            values[name] = [math.radians(v) for v in values.pop(f"{name}_deg")]
    t = values["t"]
    for k in range(1, len(t)):
        if not t[k] > t[k - 1]:
            raise RecordedMotionError(
                f"{source}: line {k + 2}: time must increase strictly; t = {t[k]!r} s follows t = {t[k - 1]!r} s"
            )
    return MotionRecord(
        tuple(t),
        tuple(values["z"]),
        tuple(values["roll"]) if "roll" in values else None,
        tuple(values["pitch"]) if "pitch" in values else None,
        source,
    )


def load_motion_csv(path: str | os.PathLike[str]) -> MotionRecord:
    """``parse_motion_csv`` of a file; an unreadable file is a ``RecordedMotionError`` naming it."""
    source = os.fspath(path)
    try:
        with open(path, encoding="utf-8") as handle:
            text = handle.read()
    except (OSError, UnicodeDecodeError) as exc:
        raise RecordedMotionError(f"{source}: cannot read the file: {exc}") from None
    return parse_motion_csv(text, source)


@dataclass(frozen=True)
class RecordedMotion:
    """Playback of a ``MotionRecord`` (already at platform scale) as a smooth, faded profile."""

    record: MotionRecord
    _: KW_ONLY
    ramp_s: float  # fade-in and fade-out length
    duration_s: float = math.inf  # inf: the whole record; else at most the record's span

    def __post_init__(self) -> None:
        from scipy.interpolate import CubicSpline

        span = self.record.span_s
        if not (math.isfinite(self.ramp_s) and self.ramp_s > 0.0):
            raise ProfileError(f"RecordedMotion: ramp_s must be finite and > 0, got {self.ramp_s!r}")
        duration = span if math.isinf(self.duration_s) else self.duration_s
        if duration > span + 1e-9:
            raise ProfileError(
                f"RecordedMotion: duration_s {self.duration_s!r} s is longer than the record "
                f"({self.record.source}: {span:.6g} s at platform scale)"
            )
        if not duration >= 2.0 * self.ramp_s:
            raise ProfileError(
                f"RecordedMotion: the record ({duration:.6g} s) is too short for a fade-in and fade-out of "
                f"{self.ramp_s!r} s each"
            )
        object.__setattr__(self, "duration_s", float(duration))
        t = np.asarray(self.record.t_s) - self.record.t_s[0]
        splines = {"z": CubicSpline(t, self.record.z_m)}
        if self.record.roll_rad is not None:
            splines["roll"] = CubicSpline(t, self.record.roll_rad)
        if self.record.pitch_rad is not None:
            splines["pitch"] = CubicSpline(t, self.record.pitch_rad)
        object.__setattr__(self, "_splines", splines)

    def _channel(self, name: str, t_s: float, window: tuple[float, float, float]) -> tuple[float, float, float]:
        spline = self._splines.get(name)
        if spline is None:
            return 0.0, 0.0, 0.0
        return windowed((float(spline(t_s)), float(spline(t_s, 1)), float(spline(t_s, 2))), window)

    def _inside(self, t_s: float) -> bool:
        return 0.0 < t_s < self.duration_s

    def sample(self, t_s: float) -> HeaveSample:
        if not self._inside(t_s):
            return HeaveSample(0.0, 0.0, 0.0)
        return HeaveSample(*self._channel("z", t_s, fade_window(t_s, ramp_s=self.ramp_s, end_s=self.duration_s)))

    def pose_sample(self, t_s: float) -> PoseSample:
        if not self._inside(t_s):
            return PoseSample(Pose(), PoseVelocity(), PoseAcceleration())
        window = fade_window(t_s, ramp_s=self.ramp_s, end_s=self.duration_s)
        z, roll, pitch = (self._channel(name, t_s, window) for name in ("z", "roll", "pitch"))
        return PoseSample(
            Pose(z_m=z[0], roll_rad=roll[0], pitch_rad=pitch[0]),
            PoseVelocity(z_mps=z[1], roll_radps=roll[1], pitch_radps=pitch[1]),
            PoseAcceleration(z_mps2=z[2], roll_radps2=roll[2], pitch_radps2=pitch[2]),
        )
